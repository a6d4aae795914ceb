// Firmware-in-the-loop figures for the real node image (atmega8 build of src/firmware under
// simavr at the firmware's 7.3728 MHz crystal, TWI at the TWBR the firmware programs):
//
// - worst-case stack depth in the busiest scenario (800 Hz, 1-sample bins: a bin close, two
//   thermometer reads and a queue push per sample, with back-to-back downloads), by stack
//   painting and by the lowest stack pointer, next to the static RAM of the ATmega8535 image;
// - the bootloader's stack depth during an upgrade;
// - the highest sample rate the firmware sustains without losing a sample (the virtual
//   accelerometer is run faster than real time until samples are overwritten), as cycles per
//   sample;
// - start-up time, reply delays against the protocol's 5 ms, and the simulator's speed.
//
// Every figure is measured here; nothing is assumed. Exit status 1 when the images are
// missing (run `make firmware`).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "fil/bus_master.h"
#include "fil/sensor_node.h"
#include "protocol/master.h"
#include "sim/sensor.h"

namespace {

using namespace plumb;  // NOLINT
namespace pr = plumb::protocol;

constexpr uint8_t kNode = 7;

struct Bench {
  fil::FirmwareImages images;
  sim::SensorSimulator physics{sim::ideal_profile(), 11};
  Eigen::RowVector3d force{0.2, 0.4, 0.89};

  std::unique_ptr<fil::SimavrSensorNode> make(double time_scale = 1.0) {
    fil::SimavrSensorNodeOptions o;
    o.images = images;
    o.address = kNode;
    o.device_time_scale = time_scale;
    o.accel = [this](double) { return physics.sample(force, 20.0).counts; };
    auto n = fil::SimavrSensorNode::create(o);
    if (!n.ok()) {
      std::fprintf(stderr, "fil_bench: %s\n", n.status().message().c_str());
      std::exit(1);
    }
    return std::move(n).value();
  }
};

Result<pr::ReplyFrame> must(Result<pr::ReplyFrame> r, const char* what) {
  if (!r.ok()) std::fprintf(stderr, "fil_bench: %s: %s\n", what, r.status().message().c_str());
  return r;
}

// For requests whose reply is not needed: a failure is still reported.
void send(Result<pr::ReplyFrame> r, const char* what) {
  static_cast<void>(must(std::move(r), what));
}

// Static RAM of an image: its __heap_start (the first byte above .data/.bss/.noinit) − 0x60.
int static_bytes(const std::string& elf) {
  auto scratch = fil::SimavrNode::create({});
  if (!scratch.ok() || !scratch.value()->load_elf(elf).ok()) return -1;
  return scratch.value()->static_end() - 0x60;
}

}  // namespace

int main() {
  Result<fil::FirmwareImages> images =
      fil::find_firmware_images({std::string(PLUMB_BINARY_DIR) + "/firmware",
                                 std::string(PLUMB_SOURCE_DIR) + "/build/firmware"});
  if (!images.ok()) {
    std::fprintf(stderr, "fil_bench: %s\n", images.status().message().c_str());
    return 1;
  }
  Bench bench;
  bench.images = images.value();
  std::printf("firmware in the loop: %s under simavr atmega8 at 7.3728 MHz\n",
              bench.images.app.c_str());

  // ---- Start-up and reply timing ---------------------------------------------------------
  {
    auto node = bench.make();
    fil::SimavrNode& mcu = node->mcu();
    fil::SimavrMaster master(mcu);
    master.set_reply_timeout_us(2000);
    double boot_ms = -1;
    for (int tries = 0; tries < 400 && boot_ms < 0; ++tries) {
      master.wait_us(1000);
      fil::ReplyTiming t;
      if (master.transact(pr::make_identify(kNode, master.seq()), &t).ok()) {
        boot_ms = 1e3 * static_cast<double>(t.request_end_cycle) / mcu.frequency_hz();
      }
    }
    std::printf(
        "start-up: power-on to the end of the first identify request answered: %.1f ms "
        "(requests sent about every 4 ms; the bootloader's CRC check of the application "
        "comes first)\n",
        boot_ms);
    master.set_reply_timeout_us(0);
    double worst_identify = 0, worst_download = 0, worst_gap = 0;
    double sum_identify = 0, sum_download = 0;
    int n_identify = 0, n_download = 0;  // answered
    uint16_t cursor = 0;
    for (int i = 0; i < 40; ++i) {
      fil::ReplyTiming t;
      if (must(master.transact(pr::make_identify(kNode, master.seq()), &t), "identify").ok()) {
        worst_identify = std::max(worst_identify, t.reply_delay_us);
        sum_identify += t.reply_delay_us;
        ++n_identify;
        worst_gap = std::max(worst_gap, t.max_word_gap_us);
      }
      master.wait_us(37000);  // 3 bins of 80 samples arrive meanwhile
      auto r =
          must(master.transact(pr::make_download(kNode, master.seq(), cursor, 7), &t), "download");
      if (r.ok()) {
        worst_download = std::max(worst_download, t.reply_delay_us);
        sum_download += t.reply_delay_us;
        ++n_download;
        worst_gap = std::max(worst_gap, t.max_word_gap_us);
        auto bins = pr::parse_download(r.value());
        if (bins.ok() && !bins->empty()) cursor = static_cast<uint16_t>(bins->back().seq + 1);
      }
    }
    std::printf(
        "application reply delay (end of request to first reply byte), worst of 40: "
        "identify %.0f us, download %.0f us (protocol limit %u us; mean %.0f / %.0f us, the "
        "commit gap alone is 191 us); longest gap between reply bytes %.0f us (one character "
        "95.5 us)\n",
        worst_identify, worst_download, pr::kMaxReplyDelayUs,
        sum_identify / std::max(1, n_identify), sum_download / std::max(1, n_download), worst_gap);
    std::printf("CPU asleep %.1f %% of the time at 800 Hz (0 %%: the main loop polls)\n",
                100.0 * mcu.sleep_cycles() / std::max<uint64_t>(1, mcu.cycle()));
  }

  // ---- Busiest scenario: stack ------------------------------------------------------------
  {
    auto node = bench.make();
    fil::SimavrNode& mcu = node->mcu();
    fil::SimavrMaster master(mcu);
    master.wait_us(150000);
    send(master.transact(
             pr::make_configure(kNode, master.seq(), {pr::kOdr800Hz, pr::kRange2g, 1}, false)),
         "configure");
    uint16_t cursor = 0;
    for (int i = 0; i < 200; ++i) {
      auto r = master.transact(pr::make_download(kNode, master.seq(), cursor, 7));
      if (r.ok()) {
        auto bins = pr::parse_download(r.value());
        if (bins.ok() && !bins->empty()) cursor = static_cast<uint16_t>(bins->back().seq + 1);
      }
      send(master.transact(pr::make_queue_status(kNode, master.seq())), "queue-status");
      send(master.transact(pr::make_identify(kNode, master.seq())), "identify");
      send(master.transact(pr::make_get_counters(kNode, master.seq())), "get-counters");
    }
    int app_static_8 = mcu.static_end() - 0x60;
    std::string app_8535 = bench.images.app;
    app_8535.replace(app_8535.find("atmega8"), 7, "atmega8535");
    int app_static_8535 = static_bytes(app_8535);
    std::printf(
        "busiest scenario (800 Hz, 1-sample bins, 800 back-to-back requests, %.2f s): "
        "stack depth %d bytes by stack pointer, %d by paint (pattern 0xA5)\n",
        static_cast<double>(mcu.cycle()) / mcu.frequency_hz(), mcu.stack_depth_by_sp(),
        mcu.stack_depth_by_paint());
    std::printf(
        "busiest scenario: %llu of %llu samples overwritten before they were read (a bin "
        "close and two thermometer reads for every sample)\n",
        static_cast<unsigned long long>(node->accel().samples_overwritten()),
        static_cast<unsigned long long>(node->accel().samples_taken()));
    std::printf(
        "static RAM: %d bytes (atmega8 image), %d bytes (atmega8535 image); "
        "static + stack = %d of the ATmega8535's 512 bytes\n",
        app_static_8, app_static_8535,
        std::max(app_static_8, app_static_8535) + mcu.stack_depth_by_sp());
  }

  // ---- Bootloader stack during an upgrade --------------------------------------------------
  if (!bench.images.app_second.empty()) {
    auto node = bench.make();
    fil::SimavrNode& mcu = node->mcu();
    fil::SimavrMaster master(mcu);
    master.wait_us(150000);
    send(master.transact(pr::make_enter_bootloader(kNode, master.seq())), "enter-bootloader");
    master.wait_us(150000);
    master.set_reply_timeout_us(300000);
    int app_depth = mcu.stack_depth_by_sp();
    mcu.restart_stack_measurement();  // from here on, the bootloader alone
    auto image = fil::SimavrNode::read_image(bench.images.app_second);
    double worst_page = 0, identify_ms = 0;
    if (image.ok()) {
      std::vector<uint8_t> bytes = image->bytes;
      bytes.resize((bytes.size() + 63) / 64 * 64, 0xFF);
      for (size_t p = 0; p < bytes.size(); p += 64) {
        fil::ReplyTiming t;
        std::span<const uint8_t> page(bytes.data() + p, 64);
        send(master.transact(
                 pr::make_boot_write_page(kNode, master.seq(), static_cast<uint16_t>(p), page), &t),
             "boot-write-page");
        worst_page = std::max(worst_page, t.reply_delay_us);
      }
      fil::ReplyTiming t;
      send(master.transact(pr::make_identify(kNode, master.seq()), &t), "boot identify");
      identify_ms = t.reply_delay_us / 1000;
    }
    std::printf(
        "bootloader: stack depth %d bytes by stack pointer, %d by paint, during a "
        "%zu-byte upgrade (application before: %d); reply delay: page write %.0f us "
        "(simavr programs flash instantly; the part takes ~4 ms per erase and per write), "
        "identify %.1f ms\n",
        mcu.stack_depth_by_sp(), mcu.stack_depth_by_paint(), image.ok() ? image->bytes.size() : 0,
        app_depth, worst_page, identify_ms);
  }

  // ---- Sustained sample rate ---------------------------------------------------------------
  {
    // A rate is sustained when, over 0.3 s of CPU time with 80-sample bins and a download
    // every 50 ms, the accelerometer never overwrote a sample before the firmware read it.
    auto sustained = [&](double scale, uint64_t* overwritten, uint64_t* taken) {
      auto node = bench.make(scale);
      fil::SimavrMaster master(node->mcu());
      master.wait_us(150000);
      uint64_t w0 = node->accel().samples_overwritten();
      uint64_t t0 = node->accel().samples_taken();
      uint16_t cursor = 0;
      for (int i = 0; i < 6; ++i) {
        master.wait_us(50000);
        auto r = master.transact(pr::make_download(kNode, master.seq(), cursor, 7));
        if (r.ok()) {
          auto bins = pr::parse_download(r.value());
          if (bins.ok() && !bins->empty()) cursor = static_cast<uint16_t>(bins->back().seq + 1);
        }
      }
      *overwritten = node->accel().samples_overwritten() - w0;
      *taken = node->accel().samples_taken() - t0;
      return *overwritten == 0;
    };
    double lo = 1.0, hi = 64.0;
    uint64_t w = 0, t = 0;
    if (!sustained(lo, &w, &t)) {
      std::printf("sample rate: 800 Hz NOT sustained: %llu of %llu samples overwritten\n",
                  static_cast<unsigned long long>(w), static_cast<unsigned long long>(t));
    } else {
      for (int i = 0; i < 10; ++i) {
        double mid = 0.5 * (lo + hi);
        (sustained(mid, &w, &t) ? lo : hi) = mid;
      }
      sustained(hi, &w, &t);
      double rate = 800.0 * lo;
      std::printf(
          "sample rate sustained: %.0f Hz (%.0f CPU cycles per sample at 7.3728 MHz, "
          "%.1fx the MMA8453Q's 800 Hz); at %.0f Hz %llu of %llu samples are lost\n",
          rate, 7372800.0 / rate, lo, 800.0 * hi, static_cast<unsigned long long>(w),
          static_cast<unsigned long long>(t));
    }
  }

  // ---- Simulator speed ---------------------------------------------------------------------
  {
    auto node = bench.make();
    auto start = std::chrono::steady_clock::now();
    node->advance_to(1.0);
    double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("simulation speed: 1 s of node time (7.37 M cycles) in %.2f s of wall time\n",
                wall);
  }
  return 0;
}
