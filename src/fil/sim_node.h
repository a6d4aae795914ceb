// A simavr node for the simulated bus of `plumb sim` (bus::SimBus): the real AVR images in
// place of the host build (bus/firmware_node.h), on the same scene (a node at rest at a random
// attitude drawn from the seed, chip temperature 20 °C + 0.5 °C · sin(2π t / 600 s)).
//
//   SimavrSimNodeOptions o;
//   o.images = find_firmware_images({build_dir + "/firmware"}).value();
//   o.address = 3; o.seed = 42;
//   auto node = make_simavr_sim_node(o);       // Result<std::unique_ptr<bus::SimNode>>
//
// Header-only, so that the fil library does not depend on the bus module; a program using it
// links plumb_fil, plumb_bus and plumb_sim. Runs at about 1.3x real time per node on one core
// (fil_bench): use it for a few nodes, or with SimBusConfig::speed below 1.
#pragma once

#include <cmath>
#include <memory>
#include <numbers>
#include <utility>
#include <vector>

#include "bus/sim_bus.h"
#include "core/status.h"
#include "fil/sensor_node.h"
#include "sim/random.h"
#include "sim/sensor.h"

namespace plumb::fil {

struct SimavrSimNodeOptions {
  FirmwareImages images;
  uint8_t address = 1;
  uint64_t seed = 1;          // attitude, sensor unit and noise (as bus::FirmwareNodeOptions)
  uint16_t bin_samples = 80;  // at 800 Hz: 10 bins per second
};

class SimavrSimNode final : public bus::SimNode {
 public:
  static Result<std::unique_ptr<bus::SimNode>> create(const SimavrSimNodeOptions& o) {
    std::unique_ptr<SimavrSimNode> n(new SimavrSimNode(o));
    SimavrSensorNodeOptions s;
    s.images = o.images;
    s.address = o.address;
    s.uid = 0x504C0000u + o.address;
    s.config = firmware::kDefaultConfig;
    s.config.bin_samples = o.bin_samples;
    SimavrSimNode* self = n.get();
    const double half_gradient = 0.5 * n->sensor_.params().thermo_gradient_c;
    s.accel = [self](double t) { return self->sensor_.sample(self->force_g_, temp_c(t)).counts; };
    s.temp_lo = [half_gradient](double t) { return temp_c(t) - half_gradient; };
    s.temp_hi = [half_gradient](double t) { return temp_c(t) + half_gradient; };
    Result<std::unique_ptr<SimavrSensorNode>> node = SimavrSensorNode::create(std::move(s));
    if (!node.ok()) return node.status();
    n->node_ = std::move(node).value();
    return std::unique_ptr<bus::SimNode>(std::move(n));
  }

  uint8_t address() const override { return address_; }
  void advance_to(double t_s) override { node_->advance_to(t_s); }
  // Words whose stop bit lies in the past go on the node's wire now, back to back: at most
  // one SimBus step (node_step_s) late.
  void on_word(bus::Word w, double end_s) override { node_->receive(w, end_s); }
  std::vector<bus::TimedWord> take_output() override {
    std::vector<bus::TimedWord> out;
    for (const SimavrSensorNode::TxWord& w : node_->take_output()) out.push_back({w.t_s, w.word});
    return out;
  }

  SimavrSensorNode& node() { return *node_; }

 private:
  explicit SimavrSimNode(const SimavrSimNodeOptions& o)
      : address_(o.address),
        sensor_(sim::paper_profile(sim::mix_seed(o.seed, 1)), sim::mix_seed(o.seed, 2)) {
    sim::Rng rng(sim::mix_seed(o.seed, 3));
    Eigen::RowVector3d f(rng.normal(), rng.normal(), rng.normal());
    force_g_ = f / f.norm();
  }
  static double temp_c(double t) { return 20.0 + 0.5 * std::sin(2 * std::numbers::pi * t / 600.0); }

  uint8_t address_;
  sim::SensorSimulator sensor_;
  Eigen::RowVector3d force_g_;
  std::unique_ptr<SimavrSensorNode> node_;
};

inline Result<std::unique_ptr<bus::SimNode>> make_simavr_sim_node(const SimavrSimNodeOptions& o) {
  return SimavrSimNode::create(o);
}

}  // namespace plumb::fil
