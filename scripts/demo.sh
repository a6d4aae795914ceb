#!/usr/bin/env bash
# The paper's whole procedure on the simulator (docs/demo.md):
#   sphere + circle campaigns -> plumb calibrate -> pointing campaign -> plumb pointing fit
#   -> a slew session across the horizon limit -> plumb demo report (figures against truth).
# Usage: scripts/demo.sh [BUILD_DIR] [OUT_DIR] [quick]
#   quick: fewer points (the end-to-end test); the full demo still takes a few minutes.
set -euo pipefail
BUILD=${1:-build}
OUT=${2:-demo-out}
MODE=${3:-full}
P="$BUILD/plumb"
SPEED=${PLUMB_DEMO_SPEED:-20}
if [ "$MODE" = quick ]; then
  POINTS=260; HELDOUT=60; STEPS=18; TRACK=8
else
  POINTS=1500; HELDOUT=150; STEPS=72; TRACK=20
fi
[ -x "$P" ] || { echo "demo: $P not found; run make first" >&2; exit 1; }
mkdir -p "$OUT"
# A fresh run: the campaign files are resumable, so old ones would be resumed, not replaced.
rm -f "$OUT"/*.csv "$OUT"/*.json "$OUT"/*.png "$OUT"/*.gp "$OUT"/*.dat "$OUT"/*.log "$OUT"/report.txt
start=$(date +%s)
step() { echo; echo "== $* ($(( $(date +%s) - start )) s)"; }

step "1/7 sphere campaign: two-axis rig, $POINTS Fibonacci points (the paper used 10,000), sensors 11 and 12"
"$P" campaign sphere --sim rig2 --seed 1 --motors 21,22 --sensors 11,12 --points "$POINTS" \
  --bin 400 --speed "$SPEED" --out "$OUT/sphere.csv"
step "2/7 held-out sphere points for the accuracy check (another rig run, $HELDOUT points)"
"$P" campaign sphere --sim rig2 --seed 2 --motors 21,22 --sensors 11,12 --points "$HELDOUT" \
  --bin 400 --speed "$SPEED" --out "$OUT/heldout.csv"
step "3/7 circle campaign: single-axis rig, 4 holder attitudes x $STEPS shaft positions"
"$P" campaign circles --sim rig1 --seed 3 --motors 23,24 --sensors 11,12 --steps "$STEPS" \
  --bin 400 --speed "$SPEED" --out "$OUT/circles.csv"
step "4/7 calibrate both sensors (plumb calibrate)"
for n in 11 12; do
  "$P" calibrate --sphere "$OUT/sphere-node$n.csv" --circles "$OUT/circles-node$n.csv" \
    --out "$OUT/cal-node$n.json" > "$OUT/calibrate-node$n.log"
  tail -n 4 "$OUT/calibrate-node$n.log"
done
step "5/7 pointing campaign: the sensors on the simulated telescope (tube 11, hour axis 12), 23 positions"
"$P" campaign pointing --sim scope --seed 4 --motors 25,26 --sensors 11,12 --astrometry 30 \
  --positions 23 --latitude 47.5 --bin 400 --speed "$SPEED" --out "$OUT/obs.csv"
"$P" pointing fit --latitude 47.5 --obs "$OUT/obs.csv" --cal "$OUT/cal-node11.json" \
  --cal-hour "$OUT/cal-node12.json" --out "$OUT/model.json" > "$OUT/pointing-fit.log"
tail -n 6 "$OUT/pointing-fit.log"
step "6/7 slew session: track, slew below the 10 deg limit and back, solving live"
"$P" campaign slew --sim scope --seed 4 --motors 25,26 --sensors 11,12 --bin 80 \
  --track "$TRACK" --slew-speed 3 --speed "$SPEED" --out "$OUT/slew.csv"
step "7/7 report"
"$P" demo report --dir "$OUT" --limit 10 --slew-speed 3 --bin-s 0.1 "${@:4}"
echo
echo "demo: done in $(( $(date +%s) - start )) s; everything is in $OUT/ (report.txt, *.png)"
