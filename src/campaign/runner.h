// The campaign runner: drives motor nodes through a list of positions, reads every sensor at
// each one after the mechanics have settled, and appends the readings to resumable CSV files.
//
// A Plan is a list of steps; each step gives the microstep target of every motor and the
// plan's own columns (the mesh point's direction, the circle run, the telescope position). At
// each step the runner
//   1. starts every motor towards its target (motor-move) and polls motor-status until no
//      motor is moving or settling (protocol/motor.h);
//   2. multicasts sync-start, so that every sensor node drops its partial bin and starts a
//      fresh one together: the first bin after it (flagged "sync") holds only samples taken
//      at rest;
//   3. downloads that bin from every sensor (and, if the plan asks, the astrometry node's
//      sky-position);
//   4. appends one row per sensor to that sensor's file and fsyncs it.
// Files: `<stem>-node<ID>.csv` per sensor (docs/formats.md, "Campaign files"); each row starts
// with the step index `point`. Restarting the same plan with the same files resumes: a point
// present in every sensor's file is done and skipped; rows of a point that only some files
// hold (a run killed between two writes) and a torn last line are cut off first. Nothing
// already recorded is rewritten. A different plan on the same files is refused.
//
//   Link link(client);                                   // a daq::BridgeClient
//   Plan plan = sphere_plan(mesh, motors, link);         // or circles_plan / pointing_plan
//   CampaignOptions o;  o.sensors = {11, 12};  o.stem = "out/sphere";
//   Result<CampaignReport> r = run_campaign(link, plan, o);
#pragma once

#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "campaign/scene.h"
#include "core/status.h"
#include "daq/bridge_client.h"
#include "mount/model.h"
#include "protocol/master.h"
#include "protocol/motor.h"

namespace plumb::campaign {

// Request/reply with the nodes through the bridge: sequence numbers and retries of
// transient failures (timeouts, CRC errors).
class Link {
 public:
  explicit Link(daq::BridgeClient& client, int retries = 6) : client_(client), retries_(retries) {}

  Result<protocol::ReplyFrame> call(protocol::Request request);
  Status sync_start();
  Result<protocol::MotorStatus> motor_status(uint8_t node);
  Result<protocol::MotorStatus> motor_move(uint8_t node, int32_t target);
  Result<protocol::MotorStatus> motor_home(uint8_t node);
  Result<protocol::MotorConfig> motor_config(uint8_t node);
  Result<protocol::MotorConfig> motor_configure(uint8_t node, const protocol::MotorConfig& c);
  Status configure_bins(uint8_t node, uint16_t bin_samples);
  Result<protocol::QueueStatus> queue_status(uint8_t node);
  Result<std::vector<protocol::Bin>> download(uint8_t node, uint16_t cursor);
  Result<protocol::SkyPositionRad> sky_position(uint8_t node);

  // Homes every motor that is not homed yet and waits until all are at rest.
  Status home_all(const std::vector<uint8_t>& motors);
  // Sends every motor its target (motor-move), without waiting.
  Status start_moves(const std::vector<uint8_t>& motors, const std::vector<int32_t>& targets);
  // Starts every motor towards its target, then waits until none is moving or settling.
  Status move_and_settle(const std::vector<uint8_t>& motors, const std::vector<int32_t>& targets,
                         double timeout_s = 600);
  // Polls motor-status until none of `motors` is moving or settling.
  Status wait_settled(const std::vector<uint8_t>& motors, double timeout_s);
  // Polls motor-status every `poll_us` (real microseconds) until no motor shows any of
  // `flags`; kUnavailable naming a motor still showing them after `timeout_s`. `positions`,
  // if given, gets each motor's last reported position.
  Status wait_clear(const std::vector<uint8_t>& motors, uint8_t flags, int poll_us,
                    double timeout_s, std::vector<int32_t>* positions = nullptr);
  // Sync-start, then the first complete bin after it from each sensor (in that order), with
  // the download cursors kept by the caller (one per sensor; empty: asked with queue-status
  // first). It polls every sensor in turn, every `poll_us` (real microseconds), until each
  // sync bin has closed, releasing the bins of the move on the way (download of cursor =
  // their seq + 1). On return `cursors` point past the bins returned, so the next call needs
  // no queue-status. A node that missed the sync-start (its bins keep coming without the
  // flag) gets it again.
  Result<std::vector<protocol::Bin>> read_sync_bins(const std::vector<uint8_t>& sensors,
                                                    std::vector<uint16_t>* cursors, int poll_us,
                                                    double timeout_s = 60);

  // Requests sent and attempts repeated (timeouts, CRC errors, late replies) since the start.
  uint64_t calls() const { return calls_; }
  uint64_t retries() const { return retries_done_; }
  // Sync-starts repeated by read_sync_bins because a node had missed one.
  uint64_t resyncs() const { return resyncs_; }

 private:
  daq::BridgeClient& client_;
  int retries_;
  uint8_t seq_ = 1;
  uint64_t calls_ = 0;
  uint64_t retries_done_ = 0;
  uint64_t resyncs_ = 0;
};

// One step of a plan.
struct PlanStep {
  std::vector<int32_t> targets;    // per motor, microsteps
  std::vector<std::string> extra;  // values of Plan::columns
  // What the operator must do by hand before this step (e.g. turn the holder of the
  // single-axis rig); empty: nothing. run_campaign asks (CampaignOptions::operator_action)
  // whenever it differs from the last step's, and after a resume.
  std::string operator_prompt;
};

struct Plan {
  std::string kind;  // "sphere", "circles", "pointing": recorded in the files
  std::vector<uint8_t> motors;
  std::vector<std::string> columns;  // the plan's own columns (after `point`)
  std::vector<PlanStep> steps;
  std::optional<uint8_t> astrometry;  // read sky-position at every step (columns ha_deg, dec_deg)
  std::string signature;              // identifies the plan: a resumed run must match it
};

// Sphere (two-axis rig): `mesh` directions in the platform frame; the inverse kinematics of
// the differential (rig::gear_angles_for, rig/two_axis.h) gives the gear angles, the motors' own
// configuration (steps per output revolution) the microsteps. With `tour`, the points are
// visited in the order of sphere_tour (short moves) instead of the mesh's; the signature says
// which, so a file of one order is never resumed with the other.
Plan sphere_plan(const std::vector<Eigen::RowVector3d>& mesh, const std::vector<uint8_t>& motors,
                 const std::vector<protocol::MotorConfig>& configs, bool tour = false);

// An order of the mesh points for the two-axis rig that keeps the gear moves short: the
// directions in rig angles θ = (α1 + α2)/2 ∈ [−π/2, π/2] (tilt) and ψ = (α1 − α2)/2 (roll,
// rig::tilt_roll) are cut into bands of θ about sqrt(4π/N) high (the mesh
// spacing), each band is swept in ψ, alternately up and down (a boustrophedon), so consecutive
// points are neighbours on the sphere and ψ never wraps around. Returns a permutation of
// 0..N−1. For a Fibonacci lattice (consecutive points 137.5° apart in longitude) it cuts the
// total gear travel by a factor of ≈ 20 (campaign_bench).
std::vector<size_t> sphere_tour(const std::vector<Eigen::RowVector3d>& mesh);
// The travel of a plan: Σ over consecutive steps of the largest |Δ| of the motors'
// targets, microsteps (both motors move at once, so the slower decides).
double plan_travel_steps(const Plan& plan);
// Circles (single-axis rig): for each of the four holder attitudes, `steps_per_circle` shaft
// positions over one revolution. motors = {shaft, holder}: a motorised holder (attitude k at
// holder position k − 1, as the simulated rig has it); motors = {shaft}: the holder is turned
// by hand, and the first step of each attitude carries an operator prompt.
Plan circles_plan(int steps_per_circle, const std::vector<uint8_t>& motors,
                  const std::vector<protocol::MotorConfig>& configs);
// Pointing: motors = {hour axis, declination axis}; positions (τ, δ) in radians.
Plan pointing_plan(const std::vector<std::pair<double, double>>& positions,
                   const std::vector<uint8_t>& motors,
                   const std::vector<protocol::MotorConfig>& configs, uint8_t astrometry);
// The paper's 23 reference positions: both sides of the pier, above `min_alt_rad` at
// latitude `latitude_rad`, spread over the sky (deterministic).
std::vector<std::pair<double, double>> reference_positions(int count, double latitude_rad,
                                                           double min_alt_rad);

struct Progress {
  size_t done = 0;  // steps complete (including those found in the files)
  size_t total = 0;
  size_t resumed = 0;    // steps found already complete at the start
  double elapsed_s = 0;  // real time since this run started
  double eta_s = 0;      // remaining, from this run's pace (0 until one step is done)
};

struct CampaignOptions {
  std::vector<uint8_t> sensors;
  std::string stem;            // files `<stem>-node<ID>.csv`
  uint16_t bin_samples = 400;  // configured on every sensor before the first step
  std::function<void(const Progress&)> progress;
  // In simulation: the truth of a bin (adds columns gx, gy, gz: the true specific force in
  // the sensor frame, standard g, and for the scope true_ha_deg, true_dec_deg).
  std::function<std::optional<BinTruth>(uint8_t node, uint16_t seq)> truth;
  const std::atomic<bool>* stop = nullptr;  // set to stop after the current step
  size_t max_steps = 0;                     // stop after this many new steps (0 = all)
  // Pause between two polls of motor-status (waiting for the motors) and of download
  // (waiting for the bin), real microseconds. Every poll is a request on the bus.
  int poll_us = 1000;
  // Start the next step's move as soon as this step's bins have been read, and write them
  // while the motors run. Off: move, settle, read, write, one step after the other.
  bool overlap = true;
  // In simulation: the simulated clock (seconds), for the timing profile of the report.
  std::function<double()> sim_clock;
  // Called with a step's operator prompt (PlanStep::operator_prompt) before its move; returns
  // when the operator has done it. An error stops the campaign (what is recorded stays; run it
  // again to resume). Required by plans with prompts.
  std::function<Status(const std::string& prompt)> operator_action;
};

// Where the time of a campaign went, summed over the steps of this run; real seconds
// (wall clock) and, with CampaignOptions::sim_clock, simulated seconds.
struct PhaseTime {
  double real_s = 0;
  double sim_s = 0;
};
struct CampaignTiming {
  PhaseTime move;        // from the first motor-move until no motor reports moving
  PhaseTime settle;      // then until no motor reports settling
  PhaseTime bin;         // then sync-start until every sensor's sync bin is downloaded
  PhaseTime record;      // the rows: truth, write + fsync (overlaps the next move with `overlap`)
  PhaseTime total;       // the whole loop over the steps
  uint64_t polls = 0;    // motor-status and download requests made while waiting
  uint64_t calls = 0;    // every request of the run
  uint64_t retries = 0;  // attempts repeated after a timeout, CRC error or late reply
  uint64_t resyncs = 0;  // sync-starts repeated (a node missed one)
};

struct CampaignReport {
  size_t steps_total = 0;
  size_t steps_resumed = 0;
  size_t steps_done_now = 0;
  bool stopped = false;  // by `stop` or `max_steps`
  std::vector<std::string> files;
  CampaignTiming timing;
};

// The file of one sensor.
std::string campaign_file(const std::string& stem, uint8_t sensor);

Result<CampaignReport> run_campaign(Link& link, const Plan& plan, const CampaignOptions& options);

}  // namespace plumb::campaign

namespace plumb::campaign {

// Joins the two sensor files of a pointing campaign (`<stem>-node<tube>.csv`,
// `<stem>-node<hour>.csv`) into the observation file `plumb pointing fit` reads
// (docs/formats.md): point, ha_deg, dec_deg (astrometry), ax, ay, az (tube, raw g), hx, hy, hz
// (hour axis, raw g), temp, htemp, and true_ha_deg, true_dec_deg when the campaign ran in
// simulation. Written atomically. InputError when a file is missing or malformed.
void write_pointing_obs(const std::string& stem, uint8_t tube, uint8_t hour,
                        const std::string& out_path);

}  // namespace plumb::campaign

namespace plumb::campaign {

// A slew session of the scope: both sensors read continuously (short bins) while the mount
// tracks at about the sidereal rate and slews between waypoints, e.g. across the horizon
// limit. One row per pair of simultaneous bins: t_s (since the session's sync-start), phase
// (track | slew), ax..az (tube, raw g), hx..hz (hour axis, raw g), temp, htemp, asem, hsem
// (the standard error of each bin mean, RMS over the axes, g); with `truth`
// also true_ha_deg, true_dec_deg (mean over the bin) and, with `true_model`, true_alt_deg.
struct SlewLeg {
  double ha_rad = 0, dec_rad = 0;  // where to go
  double track_s = 0;              // then track (hour axis at ~sidereal rate) this long
};
struct SlewOptions {
  std::vector<uint8_t> motors;   // hour axis, declination axis
  std::vector<uint8_t> sensors;  // tube, hour axis
  uint16_t bin_samples = 80;     // 0.1 s bins
  double slew_deg_s = 3;         // slew speed of both axes
  std::string out;               // CSV, written atomically at the end
  std::function<std::optional<BinTruth>(uint8_t node, uint16_t seq)> truth;
  const mount::MountModel* true_model = nullptr;
};
struct SlewReport {
  size_t rows = 0;
  size_t rows_without_truth = 0;  // simulation: pairs left out because no truth was recorded
};
Result<SlewReport> run_slew(Link& link, const std::vector<SlewLeg>& legs, const SlewOptions& o);

}  // namespace plumb::campaign
