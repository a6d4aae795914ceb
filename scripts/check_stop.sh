#!/usr/bin/env bash
# The interlock's stop in the demo's slew session, against the simulator's truth
# (docs/interlock.md "The demo"). The scope's plumb sim ran with --interlock-stop: the tube
# node's interlock pin is the motors' stop input, and sim-scope.log has every pin change with
# the true pose, altitude and axis rates at that instant; truth-scope.csv has the true
# altitude of the optical axis at the start and end of every bin of the tube node.
# Usage: scripts/check_stop.sh OUT TUBE LIMIT_DEG TRIP_DEG BIN_S ACCEL_DEG_S2
#   TRIP_DEG: the record's trip altitude, limit + margin (plumb interlock show).
#   ACCEL_DEG_S2: the axes' acceleration (the scope's motors: 20 deg/s^2).
# It takes the first stop for "below the limit" after the pin was armed (had read go; stops
# for other reasons, e.g. |a| outside the window in a fast slew, are listed) and finds the true crossing of
# TRIP_DEG in the tube node's bins just before it (linear within the bin). Checks:
#   - the lowest true altitude from the stop until the pin reads go again (or 10 s) is above
#     LIMIT - margin;
#   - the pin's latency from the true crossing of TRIP_DEG is at most 1.6 bins + margin / rate
#     (+ 2 ms: the tube node runs the motors in 1 ms slices, so the pin reaches them within
#     one). An ideal sensor's pin stops 0.5-1.5 bins after the crossing plus the node's
#     arithmetic (the simavr test requires 0.4-1.6 bins). The node's own altitude error
#     (without the tables: up to 39' on a paper unit, docs/interlock.md), which the margin is
#     there to cover, moves its crossing by up to margin / rate. Measured 0.54-1.30 bins over
#     five e2e runs (2026-12-20; docs/demo.md; 1.62 and 1.72 bins before the motors ran in step
#     with the tube node, when a long bus step delayed the stop). Whether the latency was
#     within 1.6 bins is printed too.
#   - the altitude lost from the crossing to rest is at most that latency bound's worth at the
#     crossing's altitude rate plus the braking (v / (2 a) of it);
#   - the armed pin never stopped for a sensor fault (saturated tube bins) in the whole run.
# The stop is drawn by plumb demo report (step 7) in OUT/horizon-slew.png, from the same files.
# Exits 1 on a failed check or when there is no armed stop to check.
set -euo pipefail
OUT=$1 TUBE=$2 LIMIT=$3 TRIP=$4 BIN_S=$5 ACCEL=$6
LOG="$OUT/sim-scope.log"
TRUTH="$OUT/truth-scope.csv"
for f in "$LOG" "$TRUTH"; do
  [ -s "$f" ] || { echo "check_stop: $f is missing or empty" >&2; exit 1; }
done
grep "plumb sim: interlock pin stop" "$LOG" | grep -v "reason below the limit" | grep "(armed)" |
  sed 's/^plumb sim: /  other stop of the armed pin: /' || true
# A sensor fault of the armed pin in the simulation is the world's fault: the tube sensor
# saturated (more than 2 g), which the mount's motion alone cannot do (docs/simulator.md,
# "Slews"). Such a stop brakes whatever move runs; in the dive it would stop it early.
FAULTS=$(grep "plumb sim: interlock pin stop" "$LOG" | grep "(armed)" | grep -c "reason sensor fault" || true)
# The first stop below the limit after an armed go, then the next go: "plumb sim: interlock pin stop at T s
# (armed): true ha H dec D alt A deg, rates RH RD deg/s".
read -r T_STOP ALT_STOP RATE_HA RATE_DEC T_GO < <(awk '
  /plumb sim: interlock pin/ {
    st = $5; t = $7; armed = ($9 == "(armed):")
    if (!found && prev_go_armed && st == "stop" && index($0, "reason below the limit")) {
      found = 1; ts = t; alt = $16; rh = $19; rd = $20
    } else if (found && st == "go" && !tgo) tgo = t
    prev_go_armed = (st == "go" && armed)
  }
  END { if (found) print ts, alt, rh, rd, (tgo ? tgo : ts + 10) }' "$LOG") || true
[ -n "${T_STOP:-}" ] || {
  echo "check_stop: FAIL: no stop of the armed interlock pin in $LOG (was plumb sim run with" \
    "--interlock-stop, the record loaded and the slew taken below the limit?)" >&2
  exit 1
}
rc=0
awk -F, -v tube="$TUBE" -v limit="$LIMIT" -v trip="$TRIP" -v bin="$BIN_S" -v accel="$ACCEL" \
  -v tstop="$T_STOP" -v altstop="$ALT_STOP" -v rh="$RATE_HA" -v rd="$RATE_DEC" -v tgo="$T_GO" \
  -v faults="$FAULTS" '
  /^#/ { next }
  !hdr { for (i = 1; i <= NF; i++) c[$i] = i; hdr = 1; next }
  $c["node"] != tube || $c["alt_start_deg"] == "" { next }
  {
    t1 = $c["t_end_s"] + 0; a0 = $c["alt_start_deg"] + 0; a1 = $c["alt_end_deg"] + 0
    t0 = have ? tprev : t1 - bin
    tprev = t1; have = 1
    # The crossing of the trip altitude downwards, the last one before the stop.
    if (t0 <= tstop && a0 >= trip && a1 < trip) {
      tcross = t0 + (t1 - t0) * (a0 - trip) / (a0 - a1); rate = (a0 - a1) / (t1 - t0); crossed = 1
    }
    if (t0 >= tstop - bin && t1 <= tgo) {
      if (!nlow || a1 < low) { low = a1; tlow = t1 }
      if (a0 < low) { low = a0; tlow = t0 }
      nlow++
    }
  }
  END {
    margin = trip - limit
    if (!crossed) { printf "check_stop: FAIL: no true crossing of %.4f deg before the stop at %.4f s\n", trip, tstop; exit 1 }
    if (!nlow) { printf "check_stop: FAIL: no truth rows after the stop at %.4f s\n", tstop; exit 1 }
    lat = tstop - tcross
    v = sqrt(rh * rh + rd * rd)
    brake_s = v / accel
    lat_max = 1.6 * bin + margin / rate + 0.002  # 0.002: the bus steps nodes every 1 ms
    allowed = rate * (lat_max + 0.5 * brake_s)
    lost = trip - low
    printf "interlock stop: trip altitude %.4f deg (limit %g + margin %.4f), pin stop at %.4f s (true altitude then %.4f deg)\n", trip, limit, margin, tstop, altstop
    printf "  latency from the true crossing (%.4f s): %.1f ms = %.2f bins of %.3f s = %.4f deg of altitude at %.3f deg/s (axes %.3f deg/s); %s 1.6 bins; bound 1.6 bins + margin/rate = %.1f ms\n", tcross, lat * 1000, lat / bin, bin, lat * rate, rate, v, (lat <= 1.6 * bin ? "within" : "NOT within (the node'"'"'s own error; not a failure)"), lat_max * 1000
    printf "  braking: %.3f s at %g deg/s^2; lowest true altitude %.4f deg at %.2f s (%.4f deg below the trip altitude, allowed %.4f; limit - margin %.4f)\n", brake_s, accel, low, tlow, lost, allowed, limit - margin
    fail = 0
    if (low <= limit - margin) { printf "check_stop: FAIL: the mount came to rest at %.4f deg, not above limit - margin %.4f\n", low, limit - margin; fail = 1 }
    if (lat < 0 || lat > lat_max) { printf "check_stop: FAIL: the pin stopped %.1f ms after the true crossing, outside 0..%.1f ms\n", lat * 1000, lat_max * 1000; fail = 1 }
    if (lost > allowed) { printf "check_stop: FAIL: %.4f deg lost after the crossing, more than the latency bound and braking allow (%.4f)\n", lost, allowed; fail = 1 }
    if (faults > 0) { printf "check_stop: FAIL: %d stop(s) of the armed pin for a sensor fault (saturated tube bins: the simulated world gave the sensor more than 2 g)\n", faults; fail = 1 }
    if (!fail) print "check_stop: ok"
    exit fail
  }' "$TRUTH" || rc=$?
exit $rc
