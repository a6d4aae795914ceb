// Scenes: the physical world behind the simulated bus of `plumb sim` and of the campaign
// tool's in-process mode. A scene builds the bus nodes of one setup (motor nodes, sensor nodes
// running the host build of the firmware on a simulated unit (simnode/sensor_node.h), an
// astrometry node) wired to one model of the mechanics, so that every sensor's true specific force
// follows from the motors' true output angles at each simulated instant (motor angles → attitude →
// gravity in the sensor frame).
//
//   rig2   the two-axis differential rig (sim::TwoAxisRig, Sec. 3.1.1): motors[0], motors[1]
//          drive the two bevel gears α1, α2; every sensor sits on the platform with its own
//          small mounting rotation.
//   rig1   the single-axis rig (sim::SingleAxisRig, Sec. 3.2.1): motors[0] turns the shaft;
//          motors[1] is the holder: its position 0..3 (microsteps) is the attitude of the
//          holder (runs 1..4). On hardware the operator turns the holder when prompted; in
//          simulation moving this node does it.
//   scope  an equatorial mount at latitude 47.5° with misalignment terms a..i drawn from the
//          seed (recorded as a mount::MountModel, moved by the simulated telescope's own
//          kinematics, sim::telescope_frames): motors[0] = hour axis τ, motors[1] = declination
//          axis δ;
//          sensors[0] on the tube (attitude A), sensors[1] on the hour axis (A1). While the
//          axes move, each sensor also feels the acceleration of its own point, ω×(ω×r) + α×r
//          and the cross terms of the two axes (Sec. 4.4), from the motors' true motion and
//          the lever arms of SceneOptions (scope_sensor_force). The astrometry node (address
//          `astrometry`) answers sky-position (protocol/motor.h) with the true (τ, δ) plus
//          astrometric noise.
//   static every sensor at rest in a fixed random attitude.
// The sensor units are drawn from (units_seed, address): the same address is the same unit in
// every scene, so a unit calibrated on the rigs is the unit later mounted on the telescope.
//
//   SceneOptions o;  o.kind = "rig2";  o.motors = {21, 22};  o.sensors = {11, 12, 13};
//   auto scene = make_scene(o);                    // Result<std::unique_ptr<Scene>>
//   SimBus bus(cfg, scene.value()->take_nodes());  // the scene outlives the bus
//   scene.value()->truth(11, seq)                  // what bin `seq` of node 11 really saw
//
// Threading: nodes run on the SimBus thread; truth() and the model accessors may be called
// from any thread.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "bus/sim_bus.h"
#include "core/status.h"
#include "core/units.h"
#include "mount/model.h"

namespace plumb::campaign {

class MotorNode;

struct SceneOptions {
  std::string kind = "rig2";  // rig2 | rig1 | scope | static
  std::vector<uint8_t> motors;
  std::vector<uint8_t> sensors;
  uint8_t astrometry = 30;  // scope only
  uint64_t seed = 1;        // the mechanics (rig imperfections, mount terms) and noise
  uint64_t units_seed = 7;  // the sensor units: unit of address k = f(units_seed, k)
  int baud = 115200;
  uint16_t bin_samples = 400;
  double gravity = 1.0;                          // local gravity / standard gravity
  double astrometry_sigma_rad = units::kArcsec;  // 1″ per coordinate
  // Scope only. Site latitude φ, radians (north positive).
  double latitude_rad = 47.5 * units::kDeg;
  // Scope only: where the sensors sit, metres, from the intersection of the axes. The tube
  // sensor's in the optical frame (x = optical axis: 0.3 m up the tube), the hour-axis
  // sensor's in the frame that turns with the hour axis (z = polar axis: 0.1 m off it).
  // Zero vectors, or kinematics = false, leave only gravity.
  Eigen::RowVector3d tube_lever_m = Eigen::RowVector3d(0.3, 0, 0);
  Eigen::RowVector3d hour_lever_m = Eigen::RowVector3d(0.1, 0, 0);
  bool kinematics = true;
  // Scope only: the tube sensor's (sensors[0]) interlock pin is wired to both motors' stop
  // input (MotorNode::set_stop_input: a moving axis brakes to rest; while the pin reads stop
  // only the reverse-only override runs), as a real mount's limit input or motor enable would
  // be, through an arming latch: the wiring is bypassed until the pin first reads go, so that a
  // mount whose node has no record yet (it reads stop from power-up) can still be homed,
  // calibrated and fitted. False: the pin drives nothing (every other scene and test).
  bool interlock_stop = false;
};

// The tube node's interlock pin changing (SceneOptions::interlock_stop), with the simulator's
// truth at that instant.
struct InterlockEvent {
  double t_s = 0;      // bus time (the end of the node step in which the pin changed)
  bool go = false;     // the pin's new state
  uint8_t reason = 0;  // why (the firmware's InterlockReason; protocol::interlock_reason_name)
  bool armed = false;  // the wiring to the motors' stop input is armed (after this event)
  double ha_rad = 0, dec_rad = 0;                // the true mechanical pose then
  double alt_rad = 0;                            // the true altitude of the optical axis then
  double ha_rate_rad_s = 0, dec_rate_rad_s = 0;  // the axes' true rates then
};

// What one bin really saw: the specific force in the sensor frame (standard g) at the
// bin's last sample and at the first sample after the previous bin closed (for the first bin
// after a sync-start that sample predates the sync), and the chip temperature at its end.
struct BinTruth {
  Eigen::RowVector3d f_start_g = Eigen::RowVector3d::Zero();
  Eigen::RowVector3d f_end_g = Eigen::RowVector3d::Zero();
  double t_end_s = 0;
  double temp_c = 0;
  // Scope only: the true mechanical (τ, δ), radians, at the bin's first and last sample.
  bool has_pose = false;
  double ha_start_rad = 0, dec_start_rad = 0, ha_end_rad = 0, dec_end_rad = 0;
};

// Where a campaign takes the truth of a bin from (the in-process scene, or the truth file of
// `plumb sim` in another process, campaign/truth_file.h): nullopt while the bin is not recorded
// (yet); an error when the source cannot be read. A Scene's truth() fits as it is.
using TruthSource = std::function<Result<std::optional<BinTruth>>(uint8_t address, uint16_t seq)>;

class Scene {
 public:
  virtual ~Scene() = default;
  // The bus nodes, once. The scene keeps pointers to them: it must outlive the bus.
  std::vector<std::unique_ptr<bus::SimNode>> take_nodes();
  // Truth for a bin that node `address` closed (by its wire seq); nullopt if unknown (the
  // last 4096 bins of each node are kept).
  std::optional<BinTruth> truth(uint8_t address, uint16_t seq) const;
  // Scope only: the true mount model (latitude, terms, attitudes) the scene follows.
  virtual const mount::MountModel* scope_model() const { return nullptr; }
  const SceneOptions& options() const { return options_; }

  // Called by the scene's sensor nodes (SimBus thread).
  virtual Eigen::RowVector3d force(size_t sensor_index, double t_s) const = 0;
  // Scope only: the true (τ, δ) at t_s (SimBus thread; the recent past or now).
  virtual std::optional<std::pair<double, double>> pose(double) const { return std::nullopt; }
  void record_bin(uint8_t address, uint16_t seq, const BinTruth& truth);
  // Also hands every recorded bin to `sink` (on the SimBus thread, in the order the bins
  // close), e.g. a campaign::TruthWriter. Set it before the bus starts.
  using TruthSink = std::function<void(uint8_t address, uint16_t seq, const BinTruth& truth)>;
  void set_truth_sink(TruthSink sink) { sink_ = std::move(sink); }
  // Hands every change of the tube node's interlock pin to `sink` (SimBus thread), scope with
  // interlock_stop only. Set it before the bus starts.
  using InterlockSink = std::function<void(const InterlockEvent& event)>;
  void set_interlock_sink(InterlockSink sink) { interlock_sink_ = std::move(sink); }
  // Hands every specific force the world gives a sensor node's sample to `probe` (SimBus
  // thread): the sensor's index in SceneOptions::sensors, the sample's bus time and the force
  // (sensor frame, standard g), i.e. exactly what the firmware's accelerometer measures. For
  // tests of the world's physics at the instants the firmware samples it. Set it before the
  // bus starts.
  using ForceProbe =
      std::function<void(size_t sensor_index, double t_s, const Eigen::RowVector3d& f_g)>;
  void set_force_probe(ForceProbe probe) { force_probe_ = std::move(probe); }

 protected:
  explicit Scene(SceneOptions options) : options_(std::move(options)) {}
  void add_sensors();
  MotorNode* add_motor(uint8_t address, const struct MotorNodeParams& params);

  SceneOptions options_;
  std::vector<std::unique_ptr<bus::SimNode>> nodes_;
  std::vector<MotorNode*> motors_;
  InterlockSink interlock_sink_;
  // Scope with interlock_stop: the pin of the tube node changed (SimBus thread).
  virtual void on_interlock(double, bool, uint8_t) {}

 private:
  // Per sensor (SimBus thread): the pose when its current bin started.
  struct SensorState {
    std::optional<std::pair<double, double>> start_pose;
  };
  std::vector<SensorState> sensors_;
  mutable std::mutex mutex_;
  std::map<uint8_t, std::map<uint16_t, BinTruth>> truth_;
  TruthSink sink_;
  ForceProbe force_probe_;
};

// Builds a scene; kInvalidInput naming the option when the kind is unknown or the number of
// motors or sensors does not fit it (rig2: 2 motors, >= 1 sensor; rig1: 2 motors (shaft,
// holder), >= 1 sensor; scope: 2 motors, 2 sensors; static: no motors, >= 1 sensor), or
// when addresses repeat or leave 1..239.
Result<std::unique_ptr<Scene>> make_scene(const SceneOptions& options);

// The specific force, standard g, in the frame of a scope sensor fixed at `lever_m` (metres)
// on the mount `m` whose axes follow pose(t) = (τ, δ) radians, from the simulated telescope's
// own kinematics (sim::telescope_frames, not the estimator's equations): gravity seen from the
// sensor's frame plus the acceleration of the sensor's point, taken
// from the exact rotations by second differences of its position over pose(t), pose(t − h),
// pose(t − 2h): for a single axis turning at rate ω with angular acceleration α this is
// ω×(ω×r) + α×r (centripetal ω²r⊥ towards the axis, tangential α r⊥); for two axes moving at
// once it includes their cross terms. Backward differences, so `pose` is only asked about the
// recent past (accurate to O(h) in α, O(h²) in ω for smooth motion). sensor 0 = tube (lever
// arm in the optical frame, TelescopeFrames::optical), 1 = hour axis (lever arm in the frame
// that turns with the hour axis, TelescopeFrames::hour). Units: lever arm m, accelerations /
// 9.80665 m/s².
Eigen::RowVector3d scope_sensor_force(
    const mount::MountModel& m, size_t sensor, const Eigen::RowVector3d& lever_m,
    const std::function<std::pair<double, double>(double t_s)>& pose, double t_s, double gravity,
    double h_s = 2e-3);

// The chip temperature of every simulated unit, °C: 20 + 0.3 sin(2π t / 900 s).
double scene_temperature_c(double t_s);

}  // namespace plumb::campaign
