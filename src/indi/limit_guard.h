// The horizon limit acting on a mount: when indi_plumb aborts the mount it snoops
// (PLUMB_LIMIT_ACTION = ABORT), decided here without INDI so that tests script the events.
//
// indi_plumb feeds it three kinds of events and carries out what it answers (sends
// TELESCOPE_ABORT_MOTION to the mount, logs every action as an INDI message):
//
//   LimitGuard guard;
//   guard.set_clear_altitude(trip_rad + hysteresis_rad);   // from each poll's Snapshot
//   Decision d = guard.on_horizon(stop, now_s);            // every poll: stop = not kAbove
//   Decision d = guard.on_target(target_alt_rad, now_s);   // the mount's TARGET_EOD_COORD
//   Decision d = guard.on_motion(slewing, now_s);          // its EQUATORIAL_EOD_COORD Busy?
//   if (d.kind == Decision::kAbort) abort_mount(); if (d.kind != kNone) log(d);
//
// Rules (docs/indi.md, "Abort action"):
//  - A trip (the horizon state turns from above to "stop") aborts at once, whatever the
//    mount is believed to be doing. "Stop" is below the limit *or unknown* (no reading, a
//    sensor that reads nonsense): the switch fails safe.
//  - While stopped, a slew the mount starts (its coordinates turn Busy, or a new target while
//    it is Busy) is aborted, unless its target's altitude is at or above the clear altitude
//    (trip + hysteresis: where the switch clears), i.e. the slew leads back above the limit.
//  - While stopped, a slew that goes on after an abort (a mount that ignored it, or a command
//    that crossed it) is aborted again, at most once per `resend_s`.
//  - Nothing is decided while disabled; enabling it while stopped counts as a trip.
// Times are seconds on any one clock; altitudes radians.
#pragma once

#include <limits>
#include <optional>

namespace plumb::indi {

class LimitGuard {
 public:
  struct Decision {
    enum Kind {
      kNone,
      kAbort,  // send TELESCOPE_ABORT_MOTION
      kAllow,  // a slew started while stopped leads back above: let through (log it)
    };
    enum Reason {
      kNoReason,
      kTrip,           // the switch tripped
      kNewSlew,        // a slew started while stopped, towards a target below the clear altitude
      kUnknownTarget,  // a slew started while stopped, with no target known
      kStillSlewing,   // the mount is still slewing after an abort
      kTargetAbove,    // (kAllow) the slew's target is above the clear altitude
    };
    Kind kind = kNone;
    Reason reason = kNoReason;
  };

  explicit LimitGuard(double resend_s = 1.0) : resend_s_(resend_s) {}

  void set_enabled(bool enabled);
  bool enabled() const { return enabled_; }
  // Where the switch clears (trip altitude + hysteresis), radians; NaN until known.
  void set_clear_altitude(double alt_rad) { clear_alt_rad_ = alt_rad; }

  // Each poll: `stop` is true when the tube is below the limit or its state is unknown.
  Decision on_horizon(bool stop, double now_s);
  // The mount published a slew target; its altitude now, radians.
  Decision on_target(double target_alt_rad, double now_s);
  // The mount published its coordinates: Busy (slewing) or not.
  Decision on_motion(bool slewing, double now_s);
  // The mount went away (disconnected, snoop changed): forget what it was doing.
  void forget_mount();

  bool stopped() const { return stop_; }
  int aborts() const { return aborts_; }

 private:
  Decision abort(Decision::Reason reason, double now_s);
  // A slew starts (or gets a new target) while stopped.
  Decision judge_slew(double now_s);

  double resend_s_;
  bool enabled_ = false;
  double clear_alt_rad_ = std::numeric_limits<double>::quiet_NaN();
  std::optional<bool> stop_known_;  // the last on_horizon's state
  bool stop_ = false;
  bool slewing_ = false;
  bool allowed_ = false;  // the current slew was let through
  std::optional<double> target_alt_rad_;
  std::optional<double> last_abort_s_;
  int aborts_ = 0;
};

const char* limit_reason_text(LimitGuard::Decision::Reason reason);

}  // namespace plumb::indi
