// The real node firmware (src/firmware, made by `make firmware`) under simavr, once for each
// target: the atmega8 build (proxy of the paper's ATmega8535), the atmega328p build on
// simavr's native core at 16 MHz, and the atmega16 build (the ATmega16A, the 8535's
// pin-compatible successor with the interlock) at 7.3728 MHz. Identify, configure, bins against the
// virtual sensor's input, queue overflow accounting, corrupted frames, firmware upgrades through
// the bootloader, whole and cut off, and the stack against the target's SRAM.
//
// The images are looked for in $PLUMB_FIRMWARE_DIR, then <build>/firmware, then
// <source>/build/firmware (find_firmware_images). Missing images fail every test with a message
// saying to run `make firmware`: a firmware-in-the-loop test that silently skipped would prove
// nothing.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fil/bus_master.h"
#include "fil/sensor_node.h"
#include "fil/simavr_node.h"
#include "firmware/app/build_config.h"
#include "firmware/app/eeprom_layout.h"
#include "firmware/app/node.h"
#include "firmware/hal/host/virtual_devices.h"
#include "protocol/crc16.h"
#include "protocol/master.h"
#include "sim/mma8451q.h"
#include "sim/sensor.h"

namespace plumb::fil {
namespace {

namespace fs = std::filesystem;
namespace pr = plumb::protocol;
namespace fw = plumb::firmware;

constexpr uint8_t kNode = 5;
constexpr uint32_t kUid = 0x504C1234;
// Power-on to the application listening: the bootloader's CRC over the application image
// takes most of it (about 85 ms at 7.3728 MHz, measured in fil_bench).
constexpr double kBootUs = 150000;

// A node on a bench: the real application and bootloader, a virtual MMA8453Q fed by the
// sensor physics simulator (ideal unit, noise on) and two virtual TMP117s.
class NodeFirmware : public ::testing::TestWithParam<FilTarget> {
 protected:
  const fw::Target& target() const { return GetParam().target; }

  void SetUp() override {
    Result<FirmwareImages> images =
        find_firmware_images({std::string(PLUMB_BINARY_DIR) + "/firmware",
                              std::string(PLUMB_SOURCE_DIR) + "/build/firmware"},
                             GetParam());
    ASSERT_TRUE(images.ok()) << images.status().message();
    images_ = images.value();
    SimavrSensorNodeOptions o;
    o.images = images_;
    o.address = kNode;
    o.uid = kUid;
    o.accel = [this](double) { return physics_.sample(force_g_, 21.0).counts; };
    o.temp_lo = [](double) { return 21.25; };
    o.temp_hi = [](double) { return 21.125; };
    auto created = SimavrSensorNode::create(o);
    ASSERT_TRUE(created.ok()) << created.status().message();
    sensor_ = std::move(created).value();
    node_ = &sensor_->mcu();
    accel_ = &sensor_->accel();
    master_ = std::make_unique<SimavrMaster>(*node_);
    master_->wait_us(kBootUs);  // start-up: bootloader CRC check of the application, sensor probing
    ASSERT_FALSE(node_->crashed()) << "pc 0x" << std::hex << node_->pc() << ": "
                                   << (node_->log().empty() ? "" : node_->log().back());
  }

  pr::ReplyFrame ok(const pr::Request& request, ReplyTiming* timing = nullptr) {
    Result<pr::ReplyFrame> r = master_->transact(request, timing);
    EXPECT_TRUE(r.ok()) << r.status().message();
    if (!r.ok()) return {};
    EXPECT_EQ(r->status, pr::kStatusOk) << pr::status_name(r->status);
    return r.value();
  }

  pr::IdentifyReply identify() {
    Result<pr::IdentifyReply> id = pr::parse_identify(ok(pr::make_identify(kNode, seq())));
    EXPECT_TRUE(id.ok()) << id.status().message();
    return id.ok() ? id.value() : pr::IdentifyReply{};
  }
  pr::QueueStatus queue_status() {
    Result<pr::QueueStatus> q = pr::parse_queue_status(ok(pr::make_queue_status(kNode, seq())));
    EXPECT_TRUE(q.ok()) << q.status().message();
    return q.ok() ? q.value() : pr::QueueStatus{};
  }
  pr::Counters counters() {
    Result<pr::Counters> c = pr::parse_counters(ok(pr::make_get_counters(kNode, seq())));
    EXPECT_TRUE(c.ok()) << c.status().message();
    return c.ok() ? c.value() : pr::Counters{};
  }
  std::vector<pr::Bin> download(uint16_t cursor, uint8_t max_bins = pr::kMaxBinsPerReply) {
    Result<std::vector<pr::Bin>> bins =
        pr::parse_download(ok(pr::make_download(kNode, seq(), cursor, max_bins)));
    EXPECT_TRUE(bins.ok()) << bins.status().message();
    return bins.ok() ? bins.value() : std::vector<pr::Bin>{};
  }
  void configure(const pr::Config& config) {
    Result<pr::Config> c = pr::parse_config(ok(pr::make_configure(kNode, seq(), config, false)));
    ASSERT_TRUE(c.ok()) << c.status().message();
    EXPECT_EQ(c->odr_code, config.odr_code);
    EXPECT_EQ(c->range_code, config.range_code);
    EXPECT_EQ(c->bin_samples, config.bin_samples);
  }
  uint8_t seq() { return master_->seq(); }

  // Resets the node into its bootloader and waits for it to listen.
  void enter_bootloader() {
    ok(pr::make_enter_bootloader(kNode, seq()));
    master_->wait_us(kBootUs);
  }

  // Upgrades the application through the bootloader with `pages` of the image (all of them
  // when -1) and returns the image.
  SimavrNode::FlashImage upgrade(const fs::path& image_path, int pages) {
    Result<SimavrNode::FlashImage> image =
        SimavrNode::read_image(image_path.string(), GetParam().mcu);
    EXPECT_TRUE(image.ok()) << image.status().message();
    if (!image.ok()) return {};
    EXPECT_EQ(image->base, 0u);
    std::vector<uint8_t> bytes = image->bytes;
    const size_t page_size = target().page_size;
    bytes.resize((bytes.size() + page_size - 1) / page_size * page_size, 0xFF);
    int total = static_cast<int>(bytes.size() / page_size);
    int n = pages < 0 ? total : std::min(pages, total);
    for (int p = 0; p < n; ++p) {
      std::span<const uint8_t> page(bytes.data() + p * page_size, page_size);
      ok(pr::make_boot_write_page(kNode, seq(), static_cast<uint16_t>(p * page_size), page));
    }
    return image.value();
  }

  FirmwareImages images_;
  sim::SensorSimulator physics_{sim::ideal_profile(), 7};
  Eigen::RowVector3d force_g_{0.31, -0.52, 0.79};
  std::unique_ptr<SimavrSensorNode> sensor_;
  SimavrNode* node_ = nullptr;
  fw::VirtualMma845x* accel_ = nullptr;
  std::unique_ptr<SimavrMaster> master_;
};

TEST_P(NodeFirmware, IdentifyWithinTheProtocolTiming) {
  ReplyTiming timing;
  Result<pr::IdentifyReply> id = pr::parse_identify(ok(pr::make_identify(kNode, seq()), &timing));
  ASSERT_TRUE(id.ok()) << id.status().message();
  EXPECT_EQ(id->node_type, pr::kNodeTypeSensor);
  EXPECT_EQ(id->protocol_version, pr::kProtocolVersion);
  EXPECT_EQ(id->fw_major, fw::kFwMajor);
  EXPECT_EQ(id->fw_minor, fw::kFwMinor);
  EXPECT_EQ(id->uid, kUid);
  uint16_t expected_caps = pr::kCapAccelOk | pr::kCapTempLoOk | pr::kCapTempHiOk |
                           pr::kCapConfigFromEeprom | pr::kCapBootloader;
  EXPECT_EQ(id->capabilities & expected_caps, expected_caps);
  // The real image names its accelerometer (the virtual MMA8453Q's WHO_AM_I 0x3A):
  // docs/protocol.md, "The sensor type".
  EXPECT_EQ(pr::sensor_code(id->capabilities), pr::kSensorMma8453q);
  EXPECT_STREQ(pr::sensor_name(id->capabilities), "mma8453q");
  EXPECT_EQ(id->capabilities & pr::kCapSensorMask, 0);
  EXPECT_TRUE(id->capabilities & pr::kCapSensorReported);
  EXPECT_EQ(id->queue_capacity, target().queue_bins);
  EXPECT_EQ(id->page_size, target().page_size);
  EXPECT_EQ(id->app_flash_size, target().boot_start);
  // The promise of docs/protocol.md: the reply starts after the 2-character commit gap and
  // within 5 ms, and its words follow without gaps longer than one character.
  double char_us = 11e6 / 115200;
  EXPECT_GE(timing.reply_delay_us, 2 * char_us);
  EXPECT_LE(timing.reply_delay_us, pr::kMaxReplyDelayUs);
  EXPECT_LE(timing.max_word_gap_us, char_us);
  EXPECT_EQ(node_->rxb8_order_violations(), 0);
  EXPECT_EQ(node_->rx_overruns(), 0);
  EXPECT_FALSE(node_->crashed());
}

TEST_P(NodeFirmware, ConfigureTakesEffect) {
  configure({pr::kOdr400Hz, pr::kRange4g, 40});
  Result<pr::Config> now = pr::parse_config(ok(pr::make_get_config(kNode, seq())));
  ASSERT_TRUE(now.ok());
  EXPECT_EQ(now->odr_code, pr::kOdr400Hz);
  EXPECT_EQ(now->range_code, pr::kRange4g);
  EXPECT_EQ(now->bin_samples, 40);
  // Bins made after it carry the new range and rate, and hold 40 samples of ±4 g counts
  // (128 per g: half the ±2 g counts of the same force).
  master_->wait_us(300000);
  pr::QueueStatus q = queue_status();
  std::vector<pr::Bin> bins = download(q.oldest_seq);
  ASSERT_FALSE(bins.empty());
  const pr::Bin& last = bins.back();
  EXPECT_EQ(pr::bin_status_range(last.status), pr::kRange4g);
  EXPECT_EQ(pr::bin_status_odr(last.status), pr::kOdr400Hz);
  EXPECT_EQ(last.n, 40);
  EXPECT_NEAR(last.sum[2] / 40.0, 0.79 * 128, 3.0);
  // A bad configuration is refused and changes nothing.
  Result<pr::ReplyFrame> bad =
      master_->transact(pr::make_configure(kNode, seq(), {9, 0, 40}, false));
  ASSERT_TRUE(bad.ok()) << bad.status().message();
  EXPECT_EQ(bad->status, pr::kStatusBadValue);
  now = pr::parse_config(ok(pr::make_get_config(kNode, seq())));
  ASSERT_TRUE(now.ok());
  EXPECT_EQ(now->odr_code, pr::kOdr400Hz);
}

// Each bin's integer sums equal the sums of exactly the samples the virtual MMA8453Q
// delivered, consecutively, bin after bin.
TEST_P(NodeFirmware, BinsMatchTheSamplesDeliveredExactly) {
  configure({pr::kOdr800Hz, pr::kRange2g, 20});
  download(queue_status().next_seq, 0);  // release the bins of the old configuration
  ASSERT_TRUE(master_->multicast(pr::make_sync_start(seq())).ok());
  master_->wait_us(120000);
  pr::QueueStatus q = queue_status();
  std::vector<pr::Bin> queued = download(q.oldest_seq);
  // A bin may have closed between the release and the synchronized start: start from the
  // first bin flagged as the first after the sync.
  auto sync = std::find_if(queued.begin(), queued.end(),
                           [](const pr::Bin& b) { return (b.status & pr::kBinSync) != 0; });
  ASSERT_NE(sync, queued.end()) << "no bin carries the sync flag";
  std::vector<pr::Bin> bins(sync, queued.end());
  ASSERT_GE(bins.size(), 3u);
  const auto& samples = accel_->delivered();

  auto matches = [&](const pr::Bin& b, size_t first) {
    if (first + b.n > samples.size()) return false;
    for (int axis = 0; axis < 3; ++axis) {
      int64_t sum = 0;
      uint64_t sumsq = 0;
      for (size_t i = first; i < first + b.n; ++i) {
        sum += samples[i][axis];
        sumsq += static_cast<uint64_t>(samples[i][axis] * samples[i][axis]);
      }
      if (sum != b.sum[axis] || sumsq != b.sumsq[axis]) return false;
    }
    return true;
  };
  // Find where the first downloaded bin starts; every later bin must follow on directly.
  std::optional<size_t> start;
  for (size_t s = 0; s + bins[0].n <= samples.size() && !start; ++s) {
    if (matches(bins[0], s)) start = s;
  }
  ASSERT_TRUE(start.has_value()) << "no run of " << bins[0].n
                                 << " delivered samples has the first bin's sums";
  size_t at = *start;
  for (size_t k = 0; k < bins.size(); ++k) {
    EXPECT_EQ(bins[k].n, 20);
    EXPECT_TRUE(matches(bins[k], at)) << "bin " << k << " (seq " << bins[k].seq << ")";
    if (k > 0) {
      EXPECT_EQ(static_cast<uint16_t>(bins[k].seq - bins[k - 1].seq), 1);
    }
    at += bins[k].n;
    EXPECT_EQ(bins[k].temp_lo, fw::VirtualTmp117::encode(21.25));
    EXPECT_EQ(bins[k].temp_hi, fw::VirtualTmp117::encode(21.125));
    EXPECT_EQ(bins[k].status & (pr::kBinI2cError | pr::kBinOverflow | pr::kBinSampleOverrun), 0);
  }
  // Mean and spread rebuilt from the integers agree with the physics within the noise.
  pr::BinStats st = pr::bin_stats(bins.back());
  Eigen::RowVector3d expected = physics_.expected_g(force_g_, 21.0);
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_NEAR(st.mean_g[axis], expected[axis], 5 * 0.98 / 256 / std::sqrt(20.0));
  }
  EXPECT_EQ(accel_->samples_overwritten(), 0u);
}

// A full queue drops new bins, never queued ones (docs/protocol.md), counts each loss, and
// flags the next bin queued; its seq shows how many were lost.
TEST_P(NodeFirmware, QueueOverflowIsAccountedAndDownloadsNeverDoubleCount) {
  configure({pr::kOdr800Hz, pr::kRange2g, 1});  // 800 bins per second
  pr::QueueStatus q0 = queue_status();
  download(q0.next_seq, 0);  // release everything queued so far
  q0 = queue_status();
  // Three queues' worth of bins at 800 per second, and some.
  master_->wait_us(1e6 * (3 * target().queue_bins + 24) / 800.0);
  pr::QueueStatus q1 = queue_status();
  uint16_t completed = static_cast<uint16_t>(q1.next_seq - q0.next_seq);
  EXPECT_GT(completed, 2 * target().queue_bins);
  EXPECT_EQ(q1.capacity, target().queue_bins);
  EXPECT_EQ(q1.fill, q1.capacity);
  EXPECT_EQ(q1.oldest_seq, q0.oldest_seq);  // nothing queued was overwritten
  // Every bin completed since q0 is either queued or counted as lost.
  EXPECT_EQ(static_cast<uint16_t>(q1.overflow_count - q0.overflow_count),
            static_cast<uint16_t>(q0.fill + completed - q1.fill));

  std::vector<pr::Bin> first = download(q1.oldest_seq, 3);
  ASSERT_EQ(first.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(first[i].seq, static_cast<uint16_t>(q1.oldest_seq + i));
    EXPECT_EQ(first[i].status & pr::kBinOverflow, 0);
  }
  // A retry with the same cursor returns the same bins (a lost reply loses nothing).
  std::vector<pr::Bin> again = download(q1.oldest_seq, 3);
  ASSERT_EQ(again.size(), 3u);
  for (size_t i = 0; i < 3; ++i) EXPECT_EQ(again[i].seq, first[i].seq);
  // Releasing all the queued bins makes room; the first bin queued after the losses carries
  // the overflow flag, and the gap in seq before it is exactly the number lost.
  uint16_t after_kept = static_cast<uint16_t>(q1.oldest_seq + q1.fill);
  download(after_kept, 0);
  master_->wait_us(3000);
  pr::QueueStatus q2 = queue_status();
  std::vector<pr::Bin> fresh = download(q2.oldest_seq, 3);
  ASSERT_FALSE(fresh.empty());
  EXPECT_NE(fresh[0].status & pr::kBinOverflow, 0);
  EXPECT_EQ(static_cast<uint16_t>(fresh[0].seq - after_kept),
            static_cast<uint16_t>(q2.overflow_count - q0.overflow_count));
  for (size_t i = 1; i < fresh.size(); ++i) EXPECT_EQ(fresh[i].status & pr::kBinOverflow, 0);
}

TEST_P(NodeFirmware, CorruptedAndTruncatedFramesAreIgnoredAndCounted) {
  pr::Counters c0 = counters();
  std::vector<uint16_t> words = pr::make_identify(kNode, seq()).words();
  std::vector<uint16_t> corrupted = words;
  corrupted[3] ^= 0x10;  // the sequence number: the CRC no longer matches
  EXPECT_TRUE(master_->send_raw(corrupted, 10000).empty());
  std::vector<uint16_t> truncated(words.begin(), words.end() - 1);
  EXPECT_TRUE(master_->send_raw(truncated, 30000).empty());  // 20 ms frame timeout
  pr::Counters c1 = counters();
  EXPECT_EQ(static_cast<uint16_t>(c1.crc_errors - c0.crc_errors), 1);
  EXPECT_EQ(static_cast<uint16_t>(c1.short_frames - c0.short_frames), 1);
  // The node still answers a good frame.
  EXPECT_EQ(identify().uid, kUid);
}

TEST_P(NodeFirmware, UpgradeThroughTheBootloaderRunsTheNewImage) {
  ASSERT_FALSE(images_.app_second.empty())
      << "no second application image (node-" << GetParam().mcu << "-v2.elf) beside " << images_.app
      << "; run `make firmware`";
  fs::path second = images_.app_second;
  enter_bootloader();
  pr::IdentifyReply in_boot = identify();
  EXPECT_NE(in_boot.node_type & pr::kNodeTypeBootloader, 0);

  SimavrNode::FlashImage image = upgrade(second, -1);
  ASSERT_FALSE(image.bytes.empty());
  uint16_t length = static_cast<uint16_t>(image.bytes.size());
  uint16_t crc = pr::crc16(image.bytes.data(), image.bytes.size());
  Result<uint16_t> node_crc = pr::parse_boot_crc(ok(pr::make_boot_crc(kNode, seq(), 0, length)));
  ASSERT_TRUE(node_crc.ok()) << node_crc.status().message();
  EXPECT_EQ(node_crc.value(), crc);
  for (size_t i = 0; i < image.bytes.size(); ++i) {
    ASSERT_EQ(node_->flash_byte(static_cast<uint32_t>(i)), image.bytes[i]) << "flash byte " << i;
  }
  ok(pr::make_boot_start_app(kNode, seq(), length, crc));
  master_->wait_us(kBootUs);
  pr::IdentifyReply after = identify();
  EXPECT_EQ(after.node_type, pr::kNodeTypeSensor);
  EXPECT_EQ(after.fw_patch, 1);
  // It also survives a power cycle: the bootloader finds the new image valid and starts it.
  node_->power_on();
  master_->wait_us(kBootUs);
  EXPECT_EQ(identify().fw_patch, 1);
}

TEST_P(NodeFirmware, UpgradeCutOffHalfwayStillBootsIntoTheBootloader) {
  ASSERT_FALSE(images_.app_second.empty()) << "no second application image (node-" << GetParam().mcu
                                           << "-v2.elf) beside " << images_.app;
  fs::path second = images_.app_second;
  enter_bootloader();
  Result<SimavrNode::FlashImage> image = SimavrNode::read_image(second.string(), GetParam().mcu);
  ASSERT_TRUE(image.ok());
  const size_t page_size = target().page_size;
  int pages = static_cast<int>((image->bytes.size() + page_size - 1) / page_size);
  upgrade(second, pages / 2);
  node_->power_on();  // power lost in the middle of the upgrade
  master_->wait_us(kBootUs);
  pr::IdentifyReply id = identify();
  EXPECT_NE(id.node_type & pr::kNodeTypeBootloader, 0);
  EXPECT_EQ(id.capabilities & pr::kCapAppValid, 0);
  EXPECT_EQ(pr::sensor_code(id.capabilities), -1);  // the bootloader drives no accelerometer
  // The upgrade can be completed from there.
  upgrade(second, -1);
  uint16_t length = static_cast<uint16_t>(image->bytes.size());
  ok(pr::make_boot_start_app(kNode, seq(), length,
                             pr::crc16(image->bytes.data(), image->bytes.size())));
  master_->wait_us(kBootUs);
  pr::IdentifyReply after = identify();
  EXPECT_EQ(after.node_type, pr::kNodeTypeSensor);
  EXPECT_EQ(after.fw_patch, 1);
}

// The HostNode-shaped calls a bus simulator uses: words handed over with their wire times,
// the reply taken with its times.
TEST_P(NodeFirmware, HostNodeShapedCallsCarryARequestAndItsReply) {
  pr::Request request = pr::make_identify(kNode, seq());
  double t = sensor_->now() + 0.001;
  double char_s = 11.0 / 115200;
  for (uint16_t w : request.words()) {
    t += char_s;
    sensor_->receive(w, t);
  }
  sensor_->advance_to(t + 0.01);
  std::vector<SimavrSensorNode::TxWord> out = sensor_->take_output();
  ASSERT_FALSE(out.empty());
  // The node's own character time: 115200 baud at 7.3728 MHz, 117647 at 16 MHz (UBRR = 16).
  const double node_char_s = static_cast<double>(node_->word_cycles()) / node_->frequency_hz();
  EXPECT_NEAR(node_char_s, char_s, 0.025 * char_s);
  std::vector<uint8_t> bytes;
  for (size_t i = 0; i < out.size(); ++i) {
    bytes.push_back(static_cast<uint8_t>(out[i].word));
    if (i > 0) {
      EXPECT_GE(out[i].t_s - out[i - 1].t_s, node_char_s * 0.999);
    }
  }
  EXPECT_GT(out.front().t_s, t);
  EXPECT_LT(out.front().t_s, t + pr::kMaxReplyDelayUs * 1e-6 + char_s);
  Result<pr::ReplyFrame> reply = pr::parse_reply(bytes);
  ASSERT_TRUE(reply.ok()) << reply.status().message();
  EXPECT_TRUE(pr::match_reply(request, reply.value()).ok());
  Result<pr::IdentifyReply> id = pr::parse_identify(reply.value());
  ASSERT_TRUE(id.ok());
  EXPECT_EQ(id->uid, kUid);
}

// docs/protocol.md promises the first reply byte within max_reply_delay_us(cmd) of the
// request (5 ms; 150 ms for the bootloader's flash commands), from the bootloader too.
TEST_P(NodeFirmware, BootloaderRepliesWithinTheProtocolTiming) {
  enter_bootloader();
  Result<SimavrNode::FlashImage> image = SimavrNode::read_image(images_.app, GetParam().mcu);
  ASSERT_TRUE(image.ok());
  uint16_t length = static_cast<uint16_t>(image->bytes.size());
  master_->set_reply_timeout_us(1e6);  // measure beyond the promise
  for (const pr::Request& r : {pr::make_identify(kNode, seq()), pr::make_get_counters(kNode, seq()),
                               pr::make_boot_crc(kNode, seq(), 0, length)}) {
    ReplyTiming timing;
    Result<pr::ReplyFrame> reply = master_->transact(r, &timing);
    ASSERT_TRUE(reply.ok()) << reply.status().message();
    EXPECT_LE(timing.reply_delay_us, pr::max_reply_delay_us(r.cmd))
        << "bootloader " << pr::command_name(r.cmd) << ": first reply byte "
        << timing.reply_delay_us / 1000 << " ms after the request";
    EXPECT_LE(timing.max_word_gap_us, 11e6 / 115200);
  }
}

// The worst-case stack while sampling at 800 Hz with 1-sample bins (a bin close, two
// thermometer reads and a queue push per sample) and back-to-back downloads: the static data
// plus that stack must fit the target's SRAM (512 B on the ATmega8535, 2 KiB on the 328P).
TEST_P(NodeFirmware, StackFitsTheTargetsSram) {
  configure({pr::kOdr800Hz, pr::kRange2g, 1});
  uint16_t cursor = queue_status().oldest_seq;
  for (int i = 0; i < 20; ++i) {
    std::vector<pr::Bin> bins = download(cursor);
    if (!bins.empty()) cursor = static_cast<uint16_t>(bins.back().seq + 1);
    identify();
  }
  int by_paint = node_->stack_depth_by_paint();
  int by_sp = node_->stack_depth_by_sp();
  EXPECT_LE(by_paint, by_sp);
  EXPECT_GT(by_sp, 0);
  int static_bytes = node_->static_end() - node_->ram_start();
  RecordProperty("stack_depth_by_sp", by_sp);
  RecordProperty("static_bytes", static_bytes);
  EXPECT_LE(static_bytes + by_sp, target().sram_bytes)
      << "static " << static_bytes << " + stack " << by_sp;
}

// The atmega328p image with an MMA8451Q: found by WHO_AM_I and reported as sensor type 1, and
// its 14-bit samples binned on the wire's 10-bit scale (mean / 16, variance / 256) within the
// rounding of firmware/app/binning.h, as the real image computes it (64-bit arithmetic on the
// AVR).
TEST(NodeFirmwareMma8451q, Atmega328pBinsFourteenBitSamplesOnTheTenBitScale) {
  Result<FirmwareImages> images =
      find_firmware_images({std::string(PLUMB_BINARY_DIR) + "/firmware",
                            std::string(PLUMB_SOURCE_DIR) + "/build/firmware"},
                           kFilAtmega328p);
  ASSERT_TRUE(images.ok()) << images.status().message();
  sim::SensorSimulator physics(sim::mma8451q_profile(4), 9);
  const Eigen::RowVector3d force_g(0.31, -0.52, 0.79);
  SimavrSensorNodeOptions o;
  o.images = images.value();
  o.address = kNode;
  o.uid = kUid;
  o.config = {pr::kOdr800Hz, pr::kRange2g, 40};
  o.accel_model = fw::AccelModel::kMma8451q;
  o.accel = [&](double) { return physics.sample(force_g, 21.0).counts; };
  auto created = SimavrSensorNode::create(o);
  ASSERT_TRUE(created.ok()) << created.status().message();
  SimavrSensorNode& node = *created.value();
  SimavrMaster master(node.mcu());
  master.wait_us(kBootUs);
  Result<pr::ReplyFrame> id_reply = master.transact(pr::make_identify(kNode, master.seq()));
  ASSERT_TRUE(id_reply.ok()) << id_reply.status().message();
  Result<pr::IdentifyReply> id = pr::parse_identify(id_reply.value());
  ASSERT_TRUE(id.ok());
  EXPECT_EQ(pr::sensor_code(id->capabilities), pr::kSensorMma8451q);
  EXPECT_STREQ(pr::sensor_name(id->capabilities), "mma8451q");
  EXPECT_TRUE(id->capabilities & pr::kCapAccelOk);
  master.wait_us(200000);
  Result<pr::ReplyFrame> dl = master.transact(pr::make_download(kNode, master.seq(), 0, 7));
  ASSERT_TRUE(dl.ok()) << dl.status().message();
  Result<std::vector<pr::Bin>> bins = pr::parse_download(dl.value());
  ASSERT_TRUE(bins.ok());
  ASSERT_GE(bins->size(), 3u);
  const auto& samples = node.accel().delivered();
  size_t at = node.accel().activations().back();
  for (const pr::Bin& b : bins.value()) {
    ASSERT_EQ(b.n, 40);
    ASSERT_LE(at + b.n, samples.size());
    const pr::BinStats st = pr::bin_stats(b);
    for (int axis = 0; axis < 3; ++axis) {
      double mean = 0, m2 = 0;
      for (size_t i = at; i < at + b.n; ++i) mean += samples[i][axis] / 40.0;
      for (size_t i = at; i < at + b.n; ++i) m2 += std::pow(samples[i][axis] - mean, 2);
      EXPECT_NEAR(st.mean_counts[axis], mean / 16, 0.5 / 40 + 1e-12) << "seq " << b.seq;
      EXPECT_NEAR(st.stddev_counts[axis] * st.stddev_counts[axis], m2 / 39 / 256, 1.0 / 39 + 1e-9)
          << "seq " << b.seq;
    }
    EXPECT_EQ(b.status & (pr::kBinSampleOverrun | pr::kBinI2cError | pr::kBinSaturated), 0);
    at += b.n;
  }
  // The 64-bit arithmetic at each bin's close costs no sample at 800 Hz.
  EXPECT_EQ(node.accel().samples_overwritten(), 0u);
  // The mean is the physics' within the bin's noise (1.98 mg per sample, over sqrt(40)).
  const Eigen::RowVector3d expected = physics.expected_g(force_g, 21.0);
  const pr::BinStats last = pr::bin_stats(bins->back());
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_NEAR(last.mean_g[axis], expected[axis], 5 * 1.98e-3 / std::sqrt(40.0));
  }
}

// tools/eeprom_image.py (the .hex avrdude programs at manufacture) writes the bytes that
// firmware::ee_make_image does, and with --app the boot record the harness writes for the image:
// so a node programmed with it boots into that application.
TEST_P(NodeFirmware, EepromImageToolMatchesTheFirmwaresLayout) {
  const fs::path out = fs::temp_directory_path() / ("plumb-ee-" + std::to_string(::getpid()));
  const std::string hex = fs::path(images_.app).replace_extension(".hex").string();
  ASSERT_TRUE(fs::exists(hex)) << hex << ": run `make firmware`";
  const std::string cmd = "python3 " + std::string(PLUMB_SOURCE_DIR) +
                          "/src/firmware/tools/eeprom_image.py --uid 0x504C1234 --address 5 "
                          "--odr 1 --range 2 --bin-samples 400 --app " +
                          hex + " --out " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream in(out);
  std::vector<uint8_t> got;
  std::string line;
  while (std::getline(in, line)) {
    ASSERT_GE(line.size(), 11u);
    const int count = std::stoi(line.substr(1, 2), nullptr, 16);
    if (std::stoi(line.substr(7, 2), nullptr, 16) != 0) continue;  // not a data record
    for (int i = 0; i < count; ++i) {
      got.push_back(static_cast<uint8_t>(std::stoi(line.substr(9 + 2 * i, 2), nullptr, 16)));
    }
  }
  fs::remove(out);
  ASSERT_EQ(got.size(), 512u);
  std::vector<uint8_t> want(512);
  fw::ee_make_image(0x504C1234, {5, {pr::kOdr400Hz, pr::kRange8g, 400}}, want.data());
  Result<SimavrNode::FlashImage> app = SimavrNode::read_image(images_.app, GetParam().mcu);
  ASSERT_TRUE(app.ok());
  uint8_t* r = want.data() + fw::kEeBoot;
  pr::put_u16(r, static_cast<uint16_t>(app->bytes.size()));
  pr::put_u16(r + 2, pr::crc16(app->bytes.data(), app->bytes.size()));
  pr::put_u16(r + fw::kEeBootSize, pr::crc16(r, fw::kEeBootSize));
  for (size_t i = 0; i < want.size(); ++i) ASSERT_EQ(got[i], want[i]) << "EEPROM byte " << i;
}

INSTANTIATE_TEST_SUITE_P(Targets, NodeFirmware,
                         ::testing::Values(kFilAtmega8, kFilAtmega328p, kFilAtmega16),
                         [](const ::testing::TestParamInfo<FilTarget>& info) {
                           return std::string(info.param.mcu);
                         });

}  // namespace
}  // namespace plumb::fil
