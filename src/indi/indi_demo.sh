#!/usr/bin/env bash
# make demo step: indi_plumb under indiserver in simulation mode, read like any INDI client.
# Moves the simulated telescope to three places (the last one below the horizon limit) and
# prints what a client sees. Then the limit stops a mount: indi_simulator_telescope, which the
# simulated sensors follow, is slewed below the limit and aborted by indi_plumb.
# Private port, HOME and INDICONFIG; everything it starts is stopped.
set -euo pipefail

build=${1:-build}
driver="$build/indi_plumb"
[[ -x "$driver" ]] || { echo "indi-demo: $driver not built" >&2; exit 1; }

work=$(mktemp -d)
port=$((20000 + RANDOM % 40000))  # private; a clash fails the first indi_getprop loudly
export HOME="$work" INDICONFIG="$work/Plumb_config.xml"
setsid indiserver -p "$port" -u "$work/indiserver.sock" "$driver" indi_simulator_telescope \
  >"$work/indiserver.log" 2>&1 &
server=$!
cleanup() { kill -TERM -- "-$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT

for _ in $(seq 50); do indi_getprop -p "$port" -t 1 "Plumb.CONNECTION.CONNECT" >/dev/null 2>&1 && break; sleep 0.1; done
set_() { indi_setprop -p "$port" "$1"; }
get_() { indi_getprop -p "$port" -t 3 "$@"; }

set_ "Plumb.SIMULATION.ENABLE=On"
set_ "Plumb.CONNECTION.CONNECT=On"
sleep 0.5
set_ "Plumb.GEOGRAPHIC_COORD.LAT;LONG;ELEV=47.9;19.0;300"
set_ "Plumb.PLUMB_HORIZON_LIMIT.LIMIT;HYSTERESIS=10;1"

show() {
  get_ Plumb.EQUATORIAL_EOD_COORD.RA Plumb.EQUATORIAL_EOD_COORD.DEC Plumb.HORIZONTAL_COORD.ALT \
       Plumb.HORIZONTAL_COORD.AZ Plumb.TELESCOPE_PIER_SIDE.PIER_EAST Plumb.PLUMB_HORIZON._STATE \
       Plumb.PLUMB_SOLUTION.SIGMA_ARCSEC Plumb.PLUMB_AVERAGE.BINS Plumb.PLUMB_AVERAGE.SIGMA_ARCSEC \
       Plumb.PLUMB_STATUS.FLAG Plumb.PLUMB_SIM_TRUTH.HA \
       Plumb.PLUMB_SIM_TRUTH.DEC | sed 's/^/    /'
}
for target in "2;30;0" "-3;-10;1" "0;-35;0"; do
  IFS=';' read -r ha dec flip <<<"$target"
  echo "indi-demo: simulated mount to HA ${ha} h, Dec ${dec}°, flipped=${flip}"
  set_ "Plumb.PLUMB_SIM_TARGET.HA;DEC;FLIP;RATE=${ha};${dec};${flip};30"
  for _ in $(seq 100); do
    [[ $(get_ -1 Plumb.PLUMB_SIM_TARGET._STATE) == Ok ]] && break
    sleep 0.1
  done
  sleep 1
  show
done

mount="Telescope Simulator"
echo "indi-demo: the limit stops a mount: '$mount' (the sensors follow it) slewed from 44° to −2° altitude"
set_ "$mount.CONNECTION.CONNECT=On"
set_ "$mount.GEOGRAPHIC_COORD.LAT;LONG;ELEV=47.9;19.0;300"
# The simulated tube back above the limit first (naming a mount while below is a trip).
set_ "Plumb.PLUMB_SIM_TARGET.HA;DEC;FLIP;RATE=2;10;0;60"
sleep 1.5
# Put the mount at hour angle 2 h, Dec +10° (a sync; RA from plumb's own sidereal time), then
# name it: the sensors follow it from there.
ra=$(get_ -1 Plumb.PLUMB_SOLUTION.LST | awk '{ r = $1 - 2; if (r < 0) r += 24; printf "%.6f", r }')
set_ "$mount.ON_COORD_SET.SYNC=On"
set_ "$mount.EQUATORIAL_EOD_COORD.RA;DEC=$ra;10"
sleep 0.5
set_ "Plumb.PLUMB_INDI_SERVER.HOST;PORT=127.0.0.1;$port"
set_ "Plumb.PLUMB_SNOOP.MOUNT_DEVICE=$mount"
sleep 1
set_ "$mount.ON_COORD_SET.SLEW=On"
set_ "$mount.EQUATORIAL_EOD_COORD.RA;DEC=$ra;-40"
for _ in $(seq 300); do
  [[ $(get_ -1 Plumb.PLUMB_LIMIT_ACTION._STATE) == Busy &&
     $(get_ -1 "$mount.EQUATORIAL_EOD_COORD._STATE") != Busy ]] && break
  sleep 0.1
done
sleep 1
get_ "$mount.EQUATORIAL_EOD_COORD._STATE" "$mount.EQUATORIAL_EOD_COORD.DEC" \
     Plumb.PLUMB_HORIZON.ALT Plumb.PLUMB_HORIZON.LIMIT Plumb.PLUMB_HORIZON._STATE \
     Plumb.PLUMB_LIMIT_ACTION._STATE Plumb.WEATHER_STATUS._STATE | sed 's/^/    /'
grep -o 'Horizon limit: TELESCOPE_ABORT_MOTION.*' "$work/indiserver.log" | sed 's/^/    /'
