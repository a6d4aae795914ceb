// Simulated sensor nodes as bus::SimBus drives them: the firmware answers on the wire (host
// build and AVR images under simavr alike), every bin is reported with what the physics gave
// its samples, and the options are checked.
#include "simnode/sensor_node.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "protocol/master.h"
#include "sim/mma8451q.h"
#include "sim/sensor.h"

namespace plumb::simnode {
namespace {

struct ClosedBin {
  protocol::Bin bin;
  BinSeen seen;
};

// Runs the node with no traffic up to `until_s`, in SimBus-like steps of 1 ms.
void run(bus::SimNode& node, double from_s, double until_s) {
  for (double t = from_s; t < until_s; t += 1e-3) node.advance_to(t);
  node.advance_to(until_s);
}

// Sends get-config to a node at `t_s` the way the SimBus does (words handed over once their
// stop bit is in the past) and checks the reply, read back with its wire times.
void expect_config_reply(bus::SimNode& n, uint8_t address, double t_s) {
  const double char_s = 11.0 / 115200;
  n.advance_to(t_s);
  protocol::Request request = protocol::make_get_config(address, 77);
  double end = t_s - 0.001;
  for (uint16_t w : request.words()) {
    end += char_s;
    n.on_word(w, std::min(end, t_s));
  }
  n.advance_to(t_s + 0.015);
  std::vector<uint8_t> bytes;
  for (const bus::TimedWord& w : n.take_output()) {
    EXPECT_EQ(w.word & protocol::kAddressFlag, 0);
    EXPECT_GT(w.end_s, t_s);
    bytes.push_back(static_cast<uint8_t>(w.word));
  }
  Result<protocol::ReplyFrame> reply = protocol::parse_reply(bytes);
  ASSERT_TRUE(reply.ok()) << reply.status().message();
  EXPECT_TRUE(protocol::match_reply(request, reply.value()).ok());
  Result<protocol::Config> config = protocol::parse_config(reply.value());
  ASSERT_TRUE(config.ok()) << config.status().message();
  EXPECT_EQ(config->bin_samples, 80);
}

TEST(SensorNode, HostBuildAnswersWordsDeliveredLikeTheSimBusDoes) {
  RestingNodeOptions o;
  o.address = 9;
  o.seed = 3;
  auto node = make_resting_node(o);
  ASSERT_TRUE(node.ok()) << node.status().message();
  EXPECT_EQ(node.value()->address(), 9);
  EXPECT_TRUE(node.value()->takes_words_early());
  expect_config_reply(*node.value(), 9, 0.200);
}

TEST(SensorNode, SimavrAnswersWordsDeliveredLikeTheSimBusDoes) {
  Result<fil::FirmwareImages> images =
      fil::find_firmware_images({std::string(PLUMB_BINARY_DIR) + "/firmware",
                                 std::string(PLUMB_SOURCE_DIR) + "/build/firmware"});
  ASSERT_TRUE(images.ok()) << images.status().message();
  RestingNodeOptions o;
  o.simavr_images = images.value();
  o.address = 9;
  o.seed = 3;
  auto node = make_resting_node(o);
  ASSERT_TRUE(node.ok()) << node.status().message();
  EXPECT_FALSE(node.value()->takes_words_early());
  // After start-up: the bootloader's CRC check takes ~90 ms.
  expect_config_reply(*node.value(), 9, 0.200);
}

TEST(SensorNode, ReportsEveryBinWithTheForceItSampled) {
  // The specific force turns about z at 1 rad/s, so its angle is the time of the sample: the
  // reported first and last forces date the samples the bin began and ended with.
  SensorNodeOptions o;
  o.address = 5;
  o.unit = sim::ideal_profile();
  o.force_g = [](double t) {
    return Eigen::RowVector3d(0.6 * std::cos(t), 0.6 * std::sin(t), 0.8);
  };
  o.temp_c = [](double) { return 21.0; };
  std::vector<ClosedBin> bins;
  std::vector<double> starts;
  o.on_bin = [&](const protocol::Bin& b, const BinSeen& seen) { bins.push_back({b, seen}); };
  o.on_bin_start = [&](double t) { starts.push_back(t); };
  auto node = make_sensor_node(std::move(o));
  ASSERT_TRUE(node.ok()) << node.status().message();
  run(*node.value(), 0, 1.25);

  ASSERT_GE(bins.size(), 10u);
  ASSERT_LE(bins.size(), 13u);
  // One start per bin, and one for the bin being collected now.
  EXPECT_EQ(starts.size(), bins.size() + 1);
  auto sample_time = [](const Eigen::RowVector3d& f) { return std::atan2(f.y(), f.x()); };
  for (size_t k = 0; k < bins.size(); ++k) {
    const ClosedBin& c = bins[k];
    if (k > 0) {
      EXPECT_EQ(c.bin.seq, static_cast<uint16_t>(bins[k - 1].bin.seq + 1));
      // 80 samples at 800 Hz.
      EXPECT_NEAR(c.seen.t_close_s - bins[k - 1].seen.t_close_s, 0.1, 5e-3);
      // The first sample was taken after the previous bin closed, the last before this one.
      const double first = sample_time(c.seen.f_first_g);
      EXPECT_GE(first, bins[k - 1].seen.t_close_s - 0.02);
      EXPECT_LE(first, bins[k - 1].seen.t_close_s + 0.02);
      EXPECT_NEAR(starts[k], first, 1e-12);
    }
    const double last = sample_time(c.seen.f_last_g);
    EXPECT_LE(last, c.seen.t_close_s);
    EXPECT_GE(last, c.seen.t_close_s - 0.02);
    // The bin's mean is the force over it, in counts of 1/256 g (an ideal unit).
    EXPECT_EQ(c.bin.n, 80);
    const Eigen::RowVector3d mean(c.bin.sum[0], c.bin.sum[1], c.bin.sum[2]);
    const Eigen::RowVector3d mid = 0.5 * (c.seen.f_first_g + c.seen.f_last_g);
    EXPECT_LT((mean / (256.0 * c.bin.n) - mid).norm(), 0.02) << k;
  }
}

TEST(SensorNode, PowerOnDelaysTheNodesBins) {
  std::vector<std::pair<protocol::Bin, double>> early, late;
  RestingNodeOptions o;
  o.address = 4;
  o.seed = 11;
  o.on_bin = [&](uint8_t address, const protocol::Bin& b, double t) {
    EXPECT_EQ(address, 4);
    early.push_back({b, t});
  };
  auto a = make_resting_node(o);
  o.power_on_s = 0.05;
  o.on_bin = [&](uint8_t, const protocol::Bin& b, double t) { late.push_back({b, t}); };
  auto b = make_resting_node(o);
  ASSERT_TRUE(a.ok() && b.ok());
  run(*a.value(), 0, 1.0);
  run(*b.value(), 0, 1.0);
  ASSERT_GE(late.size(), 8u);
  for (size_t k = 0; k < late.size(); ++k) {
    EXPECT_EQ(late[k].first.seq, early[k].first.seq);
    EXPECT_NEAR(late[k].second - early[k].second, 0.05, 1e-9);
  }
}

TEST(SensorNode, RestingNodesOfOneSeedAreOneUnitAtOneAttitude) {
  auto sums = [](uint64_t seed) {
    std::vector<int32_t> out;
    RestingNodeOptions o;
    o.seed = seed;
    o.on_bin = [&](uint8_t, const protocol::Bin& b, double) {
      out.insert(out.end(), b.sum, b.sum + 3);
    };
    auto node = make_resting_node(o);
    PLUMB_CHECK(node.ok());
    run(*node.value(), 0, 0.6);
    return out;
  };
  const std::vector<int32_t> a = sums(42);
  EXPECT_FALSE(a.empty());
  EXPECT_EQ(a, sums(42));
  EXPECT_NE(a, sums(43));
}

// The per-axis scatter of consecutive bin means of a node at rest, in g (bins on the wire's
// 10-bit scale, 256 counts per g, whichever part the node carries).
double bin_scatter_g(const sim::SensorParams& unit, firmware::AccelModel model) {
  SensorNodeOptions o;
  o.address = 6;
  o.unit = unit;
  o.accel_model = model;
  o.noise_seed = 5;
  o.force_g = [](double) { return Eigen::RowVector3d(0.3, -0.4, 0.866); };
  o.temp_c = [](double) { return 20.0; };
  std::vector<Eigen::RowVector3d> means;
  o.on_bin = [&](const protocol::Bin& b, const BinSeen&) {
    means.push_back(Eigen::RowVector3d(b.sum[0], b.sum[1], b.sum[2]) / (256.0 * b.n));
  };
  auto node = make_sensor_node(std::move(o));
  PLUMB_CHECK(node.ok());
  run(*node.value(), 0, 4.05);
  PLUMB_CHECK(means.size() > 30);
  double ss = 0;
  int count = 0;
  for (size_t k = 2; k < means.size(); ++k, count += 3) {
    ss += (means[k] - means[k - 1]).squaredNorm() / 2;
  }
  return std::sqrt(ss / count);
}

// The MMA8451Q node's bins carry its 14-bit noise, not the 10-bit part's: the datasheet's
// 99 ug/sqrt(Hz) over the 400 Hz bandwidth of 800 Hz sampling, averaged over 80 samples, is
// 99e-6 * sqrt(400) / sqrt(80) = 2.2e-4 g per axis (the paper's MMA8453Q unit: about 4e-4).
TEST(SensorNode, AnMma8451qNodeBinsItsOwnNoise) {
  const double fine = bin_scatter_g(sim::mma8451q_profile(3), firmware::AccelModel::kMma8451q);
  const double coarse = bin_scatter_g(sim::paper_profile(3), firmware::AccelModel::kMma8453q);
  RecordProperty("mma8451q_bin_sigma_ug", static_cast<int>(fine * 1e6));
  RecordProperty("mma8453q_bin_sigma_ug", static_cast<int>(coarse * 1e6));
  EXPECT_GT(fine, 0.6 * 2.2e-4);
  EXPECT_LT(fine, 1.4 * 2.2e-4);
  EXPECT_GT(coarse, 1.5 * fine);
}

TEST(SensorNode, RejectsAUnitThatIsNotItsAccelerometerAndAQueueOutOfRange) {
  SensorNodeOptions o;
  o.address = 13;
  o.force_g = [](double) { return Eigen::RowVector3d(0, 0, 1); };
  o.temp_c = [](double) { return 20.0; };
  o.unit = sim::paper_profile(1);  // 256 counts per g
  o.accel_model = firmware::AccelModel::kMma8451q;
  auto wrong = make_sensor_node(o);
  ASSERT_FALSE(wrong.ok());
  EXPECT_EQ(wrong.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(wrong.status().message().find("use sim::mma8451q_profile"), std::string::npos)
      << wrong.status().message();
  o.accel_model = firmware::AccelModel::kMma8453q;
  o.queue_bins = 0;
  auto empty = make_sensor_node(o);
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("queue_bins 0 is outside 1..48"), std::string::npos)
      << empty.status().message();
  o.queue_bins = firmware::kAtmega328p.queue_bins;
  EXPECT_TRUE(make_sensor_node(o).ok());
}

TEST(SensorNode, RejectsAMissingWorldAndTruthFromSimavr) {
  SensorNodeOptions o;
  o.address = 12;
  o.force_g = [](double) { return Eigen::RowVector3d(0, 0, 1); };
  auto no_temp = make_sensor_node(o);
  ASSERT_FALSE(no_temp.ok());
  EXPECT_EQ(no_temp.status().code(), StatusCode::kInvalidInput);
  EXPECT_EQ(no_temp.status().message(),
            "simulated sensor node 12: force_g and temp_c are both required");

  o.temp_c = [](double) { return 20.0; };
  o.simavr_images = fil::FirmwareImages{"node.elf", "boot.elf", ""};
  o.on_bin = [](const protocol::Bin&, const BinSeen&) {};
  auto avr = make_sensor_node(o);
  ASSERT_FALSE(avr.ok());
  EXPECT_EQ(avr.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(avr.status().message().find("use the host build for ground truth"), std::string::npos)
      << avr.status().message();
}

}  // namespace
}  // namespace plumb::simnode
