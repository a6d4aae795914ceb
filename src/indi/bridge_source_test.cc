#include "indi/bridge_source.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <numbers>
#include <vector>

#include "core/units.h"
#include "indi/driver_core.h"
#include "mount/model.h"
#include "mount/optical_axis.h"
#include "protocol/bin_test_support.h"
#include "sim/telescope.h"

namespace plumb::indi {
namespace {

using plumb::units::kDeg;
using plumb::units::kPi;

// A bin of `n` samples with mean `g` and both thermometers (protocol::make_dithered_bin).
protocol::Bin make_bin(const Eigen::RowVector3d& g, double temp_lo_c, double temp_hi_c,
                       uint16_t seq, int n = 400) {
  return protocol::make_dithered_bin(g, seq, n, temp_lo_c, temp_hi_c);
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

live::Setup paper_setup() {
  return {.model = sim::paper_telescope().truth,
          .tube_node = 1,
          .hour_node = 2,
          .tube_cal = sensor::Calibration(),
          .hour_cal = sensor::Calibration()};
}

struct Rig {
  sim::Telescope scope{sim::paper_telescope(), 5};
  FakeReader* reader = new FakeReader;
  BridgeSource source{std::unique_ptr<NodeReader>(reader), paper_setup()};
};

// The bins as the nodes sent them, solved by the live pipeline as the driver does.
TEST(BridgeSource, ReadsTheNodesBins) {
  Rig rig;
  live::Pipeline pipeline(rig.source.setup(), {.average_window_s = 0});
  uint16_t seq = 1;
  for (auto [tau, delta] : {std::pair{0.6, 0.3}, std::pair{-1.2, 2.6}, std::pair{2.0, -0.4}}) {
    const sim::TelescopeReading r = rig.scope.read(tau, delta);
    rig.reader->bins.insert_or_assign(1, make_bin(r.tube_g, 15, 15.25, seq));
    rig.reader->bins.insert_or_assign(2, make_bin(r.hour_g, 15, 15.25, seq));
    ++seq;
    const Result<SourceBins> b = rig.source.read(1000 + seq);
    ASSERT_TRUE(b.ok()) << b.status().message();
    ASSERT_TRUE(b->hour.has_value());
    EXPECT_EQ(b->tube.node, 1);
    EXPECT_EQ(b->hour->node, 2);
    EXPECT_LT((b->tube.raw_g - r.tube_g).norm(), 3e-3);  // 1/256 g counts, dithered
    EXPECT_DOUBLE_EQ(b->tube.temp_hi_c, 15.25);
    pipeline.add(*b->hour);
    pipeline.add(b->tube);
    pipeline.flush();
    ASSERT_TRUE(pipeline.latest().has_value());
    const live::Output& o = *pipeline.latest();
    EXPECT_EQ(o.solution.flag, mount::Flag::kOk);
    ASSERT_TRUE(o.hour_used);
    const double err = std::hypot(wrap_pi(o.solution.ha_rad - tau) * std::cos(delta),
                                  wrap_pi(o.solution.dec_rad - delta));
    // Noise 2e-4 g plus the bins' rounding: within 5σ of the solver's own uncertainty.
    EXPECT_LT(err, 5 * o.solution.sigma_rad + 1e-4) << tau << " " << delta;
    EXPECT_NEAR(o.alt_rad, mount::altitude(sim::paper_telescope().truth, tau, delta), 1e-3);
  }
}

// A bin is stamped with the time it was first read; it ended at most a period (here 0.5 s)
// before, and after the last read of its predecessor.
TEST(BridgeSource, StampsEachBinWithItsFirstRead) {
  Rig rig;
  const Eigen::RowVector3d g(0, 0, 1);
  rig.reader->bins.insert_or_assign(1, make_bin(g, 15, 15, 40));
  Result<SourceBins> b = rig.source.read(1000.0);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->tube.t_s, 1000.0);
  EXPECT_DOUBLE_EQ(b->tube.t_err_s, 0.5);  // nothing read before: one period
  EXPECT_EQ(b->tube.received_s, 1000.0);
  b = rig.source.read(1000.2);  // the same bin
  EXPECT_EQ(b->tube.t_s, 1000.0);
  EXPECT_EQ(b->tube.received_s, 1000.2);
  rig.reader->bins.insert_or_assign(1, make_bin(g, 15, 15, 41));
  b = rig.source.read(1000.3);
  EXPECT_EQ(b->tube.t_s, 1000.3);
  EXPECT_NEAR(b->tube.t_err_s, 0.1, 1e-9);  // bin 40 was still there at 1000.2
  rig.reader->bins.insert_or_assign(1, make_bin(g, 15, 15, 45));
  b = rig.source.read(1003.0);
  EXPECT_DOUBLE_EQ(b->tube.t_err_s, 0.5);  // bins were missed: one period again
}

TEST(BridgeSource, TubeNodeSilentIsAnErrorNamingIt) {
  Rig rig;
  const Result<SourceBins> s = rig.source.read(1000);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(s.status().message(), "tube sensor: node 1: ReadLatest: no reply within 7.0 ms");
}

TEST(BridgeSource, HourNodeSilentLeavesTheTubeAlone) {
  Rig rig;
  rig.reader->bins.insert_or_assign(1, make_bin(rig.scope.read(0.5, 0.2).tube_g, 15, 15, 1));
  const Result<SourceBins> s = rig.source.read(1000);
  ASSERT_TRUE(s.ok());
  EXPECT_FALSE(s->hour.has_value());
}

TEST(BridgeSource, RejectsAnEmptyBin) {
  Rig rig;
  protocol::Bin b = make_bin(Eigen::RowVector3d(0, 0, 1), 15, 15, 1);
  b.n = 0;
  rig.reader->bins.insert_or_assign(1, b);
  const Result<SourceBins> s = rig.source.read(1000);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("node 1"), std::string::npos);
}

// The driver's average over the bridge: ReadLatest returns the node's latest bin until it
// closes the next, so polls and samples that see the same seq add it once, stamped with the
// time it was first read.
TEST(BridgeSource, TheAverageTakesEachBinOnce) {
  auto* reader = new FakeReader;
  const mount::MountModel truth = sim::paper_telescope().truth;
  DriverCore core(
      std::make_unique<BridgeSource>(std::unique_ptr<NodeReader>(reader), paper_setup()));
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
