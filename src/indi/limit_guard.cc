#include "indi/limit_guard.h"

#include <cmath>

namespace plumb::indi {

void LimitGuard::set_enabled(bool enabled) {
  if (enabled && !enabled_) stop_known_.reset();  // re-decided (a trip if stopped) next poll
  enabled_ = enabled;
}

LimitGuard::Decision LimitGuard::abort(Decision::Reason reason, double now_s) {
  last_abort_s_ = now_s;
  allowed_ = false;
  ++aborts_;
  return {Decision::kAbort, reason};
}

LimitGuard::Decision LimitGuard::judge_slew(double now_s) {
  if (!target_alt_rad_) return abort(Decision::kUnknownTarget, now_s);
  // NaN (clear altitude not known yet) compares false: aborted.
  if (*target_alt_rad_ >= clear_alt_rad_) {
    allowed_ = true;
    return {Decision::kAllow, Decision::kTargetAbove};
  }
  return abort(Decision::kNewSlew, now_s);
}

LimitGuard::Decision LimitGuard::on_horizon(bool stop, double now_s) {
  const bool tripped = stop && stop_known_ != true;
  stop_known_ = stop;
  stop_ = stop;
  if (!stop) allowed_ = false;
  if (!enabled_) return {};
  if (tripped) return abort(Decision::kTrip, now_s);
  if (stop && slewing_ && !allowed_ && last_abort_s_ && now_s - *last_abort_s_ >= resend_s_)
    return abort(Decision::kStillSlewing, now_s);
  return {};
}

LimitGuard::Decision LimitGuard::on_target(double target_alt_rad, double now_s) {
  target_alt_rad_ = target_alt_rad;
  // A new target while the mount is already slewing is a new slew; one that comes before the
  // coordinates turn Busy is judged when they do.
  if (!enabled_ || !stop_ || !slewing_) return {};
  return judge_slew(now_s);
}

LimitGuard::Decision LimitGuard::on_motion(bool slewing, double now_s) {
  const bool started = slewing && !slewing_;
  slewing_ = slewing;
  if (!slewing) allowed_ = false;
  if (!enabled_ || !stop_ || !slewing) return {};
  if (started) return judge_slew(now_s);
  if (!allowed_ && (!last_abort_s_ || now_s - *last_abort_s_ >= resend_s_))
    return abort(Decision::kStillSlewing, now_s);
  return {};
}

void LimitGuard::forget_mount() {
  slewing_ = false;
  allowed_ = false;
  target_alt_rad_.reset();
}

const char* limit_reason_text(LimitGuard::Decision::Reason reason) {
  switch (reason) {
    case LimitGuard::Decision::kTrip:
      return "the horizon switch tripped";
    case LimitGuard::Decision::kNewSlew:
      return "a slew started below the limit, towards a target below it";
    case LimitGuard::Decision::kUnknownTarget:
      return "a slew started below the limit, to no known target";
    case LimitGuard::Decision::kStillSlewing:
      return "the mount is still slewing below the limit after an abort";
    case LimitGuard::Decision::kTargetAbove:
      return "the slew leads back above the limit";
    case LimitGuard::Decision::kNoReason:
      break;
  }
  return "";
}

}  // namespace plumb::indi
