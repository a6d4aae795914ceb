#include "indi/bridge_source.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <numbers>

#include "indi/driver_core.h"
#include "mount/model.h"
#include "mount/optical_axis.h"
#include "sim/telescope.h"

namespace plumb::indi {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180;

// A bin of `n` 10-bit samples (±2 g range, 256 counts/g) whose mean is `g`: each sample is
// round(g·256 + dither) with a deterministic dither spread over one count, as a converter with
// ~1 LSB of noise would produce.
protocol::Bin make_bin(const Eigen::RowVector3d& g, double temp_lo_c, double temp_hi_c,
                       uint16_t seq, int n = 400) {
  protocol::Bin b{};
  b.seq = seq;
  b.n = static_cast<uint16_t>(n);
  for (int a = 0; a < 3; ++a) {
    int64_t sum = 0, sumsq = 0;
    for (int i = 0; i < n; ++i) {
      const double dither = (i + 0.5) / n - 0.5 + 0.37 * std::sin(1.7 * i + a);
      const int c = static_cast<int>(std::lround(g[a] * 256 + dither));
      sum += c;
      sumsq += int64_t(c) * c;
    }
    b.sum[a] = static_cast<int32_t>(sum);
    b.sumsq[a] = static_cast<uint32_t>(sumsq);
  }
  b.temp_lo = static_cast<int16_t>(std::lround(temp_lo_c * 128));
  b.temp_hi = static_cast<int16_t>(std::lround(temp_hi_c * 128));
  b.status = protocol::bin_status_with_config(0, protocol::kRange2g, protocol::kOdr800Hz);
  return b;
}

class FakeReader : public NodeReader {
 public:
  std::map<int, Result<protocol::Bin>> bins;
  Result<protocol::Bin> read_latest(uint8_t node) override {
    auto it = bins.find(node);
    if (it == bins.end())
      return Status(StatusCode::kUnavailable,
                    "node " + std::to_string(node) + ": ReadLatest: no reply within 7.0 ms");
    return it->second;
  }
  std::string describe() const override { return "fake bus"; }
};

TEST(SampleFromBin, RebuildsMeanSpreadAndTemperatures) {
  const Eigen::RowVector3d g(0.3, -0.5, 0.81);
  protocol::Bin b = make_bin(g, 12.25, 12.5, 7);
  b.temp_hi = protocol::kTempInvalid;
  const SensorSample s = sample_from_bin(b, "tube", 3, 100.0);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(s.raw_g[k], g[k], 2e-4);
  EXPECT_GT(s.spread_g, 0.1 / 256);  // the dither is there
  EXPECT_LT(s.spread_g, 1.0 / 256);
  EXPECT_DOUBLE_EQ(s.temp_lo_c, 12.25);
  EXPECT_TRUE(std::isnan(s.temp_hi_c));
  EXPECT_EQ(s.node, 3);
  EXPECT_EQ(s.role, "tube");
  EXPECT_EQ(s.seq, 7);
}

struct Rig {
  sim::Telescope scope{sim::paper_telescope(), 5};
  FakeReader* reader = new FakeReader;
  BridgeSource source;
  Rig()
      : source(std::unique_ptr<NodeReader>(reader), 1, 2,
               LiveSolver(sim::paper_telescope().truth, sensor::Calibration(),
                          sensor::Calibration())) {}
};

TEST(BridgeSource, SolvesFromTheNodesBins) {
  Rig rig;
  const mount::MountModel& truth = rig.scope.config().truth;
  for (auto [tau, delta] : {std::pair{0.6, 0.3}, std::pair{-1.2, 2.6}, std::pair{2.0, -0.4}}) {
    const sim::TelescopeReading r = rig.scope.read(tau, delta);
    rig.reader->bins.insert_or_assign(1, make_bin(r.tube_g, 15, 15.25, 1));
    rig.reader->bins.insert_or_assign(2, make_bin(r.hour_g, 15, 15.25, 1));
    const Result<LiveSample> s = rig.source.read(1000);
    ASSERT_TRUE(s.ok()) << s.status().message();
    EXPECT_EQ(s->flag, SolutionFlag::kOk);
    ASSERT_EQ(s->sensors.size(), 2u);
    const HaDec want = mount::pointing_of(truth, {tau, delta});
    const double err =
        separation_rad(s->pointing.ha_rad, s->pointing.dec_rad, want.ha_rad, want.dec_rad);
    // Noise 2e-4 g plus the bins' rounding: within 5σ of the solver's own uncertainty.
    EXPECT_LT(err, 5 * s->sigma_rad + 1e-4) << tau << " " << delta;
    EXPECT_NEAR(s->alt_rad, mount::altitude(truth, tau, delta), 1e-3);
    EXPECT_EQ(std::abs(s->mech.dec_rad) > kPi / 2, std::abs(delta) > kPi / 2);
  }
}

TEST(BridgeSource, TubeNodeSilentIsAnErrorNamingIt) {
  Rig rig;
  const Result<LiveSample> s = rig.source.read(1000);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(s.status().message(), "tube sensor: node 1: ReadLatest: no reply within 7.0 ms");
}

TEST(BridgeSource, HourNodeSilentLeavesTheTubeAlone) {
  Rig rig;
  rig.reader->bins.insert_or_assign(1, make_bin(rig.scope.read(0.5, 0.2).tube_g, 15, 15, 1));
  const Result<LiveSample> s = rig.source.read(1000);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->sensors.size(), 1u);
}

TEST(BridgeSource, RejectsAnEmptyBin) {
  Rig rig;
  protocol::Bin b = make_bin(Eigen::RowVector3d(0, 0, 1), 15, 15, 1);
  b.n = 0;
  rig.reader->bins.insert_or_assign(1, b);
  const Result<LiveSample> s = rig.source.read(1000);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("node 1"), std::string::npos);
}

// The driver's average over the bridge: ReadLatest returns the node's latest bin until it
// closes the next, so polls and samples that see the same seq add it once, stamped with the
// time it was first read.
TEST(BridgeSource, TheAverageTakesEachBinOnce) {
  auto* reader = new FakeReader;
  const mount::MountModel truth = sim::paper_telescope().truth;
  DriverCore core(std::make_unique<BridgeSource>(
      std::unique_ptr<NodeReader>(reader), 1, 2,
      LiveSolver(truth, sensor::Calibration(), sensor::Calibration())));
  DriverConfig c;
  c.site = {47.9 * kPi / 180, 19 * kPi / 180, 0};
  ASSERT_TRUE(core.set_config(c).ok());
  // The mount at rest, noise-free: every bin the same (no motion for the averager to see).
  auto close_bin = [&](uint16_t seq) {
    reader->bins.insert_or_assign(1, make_bin(mount::tube_reading(truth, 0.6, 0.3), 15, 15, seq));
    reader->bins.insert_or_assign(2, make_bin(mount::hour_reading(truth, 0.6), 15, 15, seq));
  };
  close_bin(100);
  Snapshot s = core.update(1000.0);
  ASSERT_TRUE(s.ok) << s.error;
  ASSERT_TRUE(s.average.has_value());
  EXPECT_EQ(s.average->bins, 1u);
  core.sample(1000.05);  // still bin 100
  close_bin(101);
  core.sample(1000.1);
  core.sample(1000.15);  // still 101
  s = core.update(1000.2);
  EXPECT_EQ(s.average->bins, 2u);
  close_bin(102);
  s = core.update(1000.3);
  ASSERT_EQ(s.average->bins, 3u);
  EXPECT_NEAR(s.average->utc_unix_s, (1000.0 + 1000.1 + 1000.3) / 3, 1e-9);
}

}  // namespace
}  // namespace plumb::indi
