#include "bus/firmware_node.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "firmware/host_node.h"
#include "sim/random.h"
#include "sim/sensor.h"

namespace plumb::bus {
namespace {

class FirmwareSimNode final : public SimNode {
 public:
  explicit FirmwareSimNode(const FirmwareNodeOptions& o)
      : options_(o),
        sensor_(sim::paper_profile(sim::mix_seed(o.seed, 1)), sim::mix_seed(o.seed, 2)) {
    sim::Rng rng(sim::mix_seed(o.seed, 3));
    Eigen::RowVector3d f(rng.normal(), rng.normal(), rng.normal());
    force_g_ = f / f.norm();
    const double half_gradient = 0.5 * sensor_.params().thermo_gradient_c;
    firmware::HostNodeOptions h;
    h.address = o.address;
    h.uid = 0x504C0000u + o.address;
    h.baud = o.baud;
    h.config = firmware::kDefaultConfig;
    h.config.bin_samples = o.bin_samples;
    h.accel = [this](double t) { return sensor_.sample(force_g_, temp_c(t)).counts; };
    h.temp_lo = [this, half_gradient](double t) { return temp_c(t) - half_gradient; };
    h.temp_hi = [this, half_gradient](double t) { return temp_c(t) + half_gradient; };
    h.on_bin_closed = [this](const uint8_t* encoded, double t_s) {
      protocol::Bin b;
      if (options_.on_bin && protocol::decode_bin(encoded, protocol::kBinSize, &b)) {
        options_.on_bin(options_.address, b, t_s + options_.power_on_s);
      }
    };
    node_ = std::make_unique<firmware::HostNode>(h);
  }

  uint8_t address() const override { return options_.address; }

  void advance_to(double t_s) override {
    if (t_s >= options_.power_on_s) node_->advance_to(t_s - options_.power_on_s);
  }

  bool takes_words_early() const override { return true; }

  void on_word(Word w, double end_s) override {
    if (end_s >= options_.power_on_s) node_->receive(w, end_s - options_.power_on_s);
  }

  std::vector<TimedWord> take_output() override {
    std::vector<TimedWord> out;
    for (const firmware::HostNode::TxWord& w : node_->take_output()) {
      out.push_back({w.t_s + options_.power_on_s, w.word});
    }
    return out;
  }

 private:
  static double temp_c(double t) { return 20.0 + 0.5 * std::sin(2 * std::numbers::pi * t / 600.0); }

  FirmwareNodeOptions options_;
  sim::SensorSimulator sensor_;
  Eigen::RowVector3d force_g_;
  std::unique_ptr<firmware::HostNode> node_;
};

}  // namespace

std::unique_ptr<SimNode> make_firmware_node(const FirmwareNodeOptions& options) {
  return std::make_unique<FirmwareSimNode>(options);
}

}  // namespace plumb::bus
