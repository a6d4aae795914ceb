// The slew session against the in-process simulated telescope: both sensors' bins are paired
// and carry the scene's true pose, from the start of the tracking to the end of the slew.
#include "campaign/slew.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "campaign/local_observatory.h"
#include "core/units.h"
#include "io/csv.h"

namespace plumb::campaign {
namespace {

using plumb::units::kDeg;

TEST(Slew, PairsBinsOfBothSensorsWithTruth) {
  SceneOptions s;
  s.kind = "scope";
  s.motors = {25, 26};
  s.sensors = {11, 12};
  auto obs = LocalObservatory::start(s, 20.0);
  ASSERT_TRUE(obs.ok()) << obs.status().message();
  Link link(obs.value()->client());
  SlewOptions o;
  o.motors = {25, 26};
  o.sensors = {11, 12};
  o.out = (std::filesystem::temp_directory_path() /
           ("plumb-slew-test-" + std::to_string(getpid()) + ".csv"))
              .string();
  Scene* scene = &obs.value()->scene();
  o.truth = [scene](uint8_t n, uint16_t seq) { return scene->truth(n, seq); };
  o.true_model = scene->scope_model();
  auto r = run_slew(link, {{0, 20 * kDeg, 2.0}, {0, 10 * kDeg, 0}}, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  // 2 s of tracking plus a 10° slew at 3°/s: at least 40 bins of 0.1 s.
  EXPECT_GT(r->rows, 40u);
  io::CsvTable t = io::read_csv(o.out);
  ASSERT_EQ(t.rows(), r->rows);
  const double first_dec = t.number(0, t.require("true_dec_deg"));
  const double last_dec = t.number(t.rows() - 1, t.require("true_dec_deg"));
  EXPECT_NEAR(first_dec, 20, 0.1);
  EXPECT_NEAR(last_dec, 10, 0.1);
}

}  // namespace
}  // namespace plumb::campaign
