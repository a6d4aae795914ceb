#include <gtest/gtest.h>

#include <string>

#include "mount/model.h"
#include "mount/rotation.h"

namespace plumb::mount {
namespace {

MountModel sample() {
  MountModel m;
  m.latitude_rad = 0.836;
  m.terms = {-9.1e-4, 1.9e-4, 0, -1.1e-4, 0, 3e-4, 0, 0, 0, 1e-3};
  m.sigma[kTermA] = 1.7e-4;
  m.fitted[kTermA] = true;
  m.tube_attitude = exp_so3(Eigen::Vector3d(0.3, -2.0, 1.0));
  m.has_hour_sensor = true;
  m.hour_attitude = exp_so3(Eigen::Vector3d(0.0, 0.1, 1.2));
  m.noise_g = 2.4e-4;
  m.fit.observations = 23;
  m.fit.gauge = {"c = 0: vertical"};
  return m;
}

TEST(ModelJson, RoundTripIsExactToRounding) {
  const MountModel m = sample();
  Result<MountModel> r = parse_model_json(model_to_json(m));
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_NEAR(r->latitude_rad, m.latitude_rad, 1e-15);
  for (int k = 0; k < kTermCount; ++k) EXPECT_DOUBLE_EQ(r->terms[k], m.terms[k]);
  EXPECT_DOUBLE_EQ(r->sigma[kTermA], 1.7e-4);
  EXPECT_TRUE(r->fitted[kTermA]);
  EXPECT_LT((r->tube_attitude - m.tube_attitude).norm(), 1e-14);
  EXPECT_TRUE(r->has_hour_sensor);
  EXPECT_LT((r->hour_attitude - m.hour_attitude).norm(), 1e-14);
  EXPECT_DOUBLE_EQ(r->noise_g, 2.4e-4);
  EXPECT_EQ(r->fit.observations, 23);
  ASSERT_EQ(r->fit.gauge.size(), 1u);
  // The same readings from the parsed model.
  EXPECT_LT((tube_reading(r.value(), 0.4, 1.9) - tube_reading(m, 0.4, 1.9)).norm(), 1e-14);
}

std::string with(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return text.replace(at, from.size(), to);
}

TEST(ModelJson, BadInputSaysWhatAndWhere) {
  const std::string good = model_to_json(sample());
  struct Case {
    std::string text;
    const char* expect;
  } cases[] = {
      {"{\"format\": ", "byte"},
      {"[]", "object"},
      {with(good, "plumb-mount-model", "plumb-calibration"), "format"},
      {with(good, "\"version\": 1", "\"version\": 2"), "version"},
      {with(good, "\"latitude_deg\"", "\"lat\""), "latitude_deg"},
      {with(good, "\"noise_g\": 0.00024", "\"noise_g\": -1"), "noise_g"},
      {with(good, "\"tf\"", "\"zz\""), "unknown term"},
      {with(good, "\"tube_attitude\"", "\"tube\""), "tube_attitude"},
      {with(good, "\"value_rad\": -0.00091", "\"value_rad\": 0.5"), "small angle"},
      {with(good, "\"value_rad\": -0.00091", "\"value_rad\": \"x\""), "finite number"},
  };
  for (const Case& c : cases) {
    Result<MountModel> r = parse_model_json(c.text);
    ASSERT_FALSE(r.ok()) << c.expect;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidInput);
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos) << r.status().message();
  }
  // A matrix that is not a rotation.
  MountModel m = sample();
  m.tube_attitude(0, 0) += 0.01;
  Result<MountModel> r = parse_model_json(model_to_json(m));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("not a rotation"), std::string::npos);
}

}  // namespace
}  // namespace plumb::mount
