#!/usr/bin/env bash
# Checks the live solutions `plumb daq --model` printed during the demo's slew session
# (OUT/live.csv) against the simulator's truth (OUT/truth-scope.csv, docs/formats.md "Scene
# truth"). Used by scripts/demo.sh (step 8); docs/demo.md explains the criteria.
# Usage: scripts/check_live.sh PLUMB OUT TUBE HOUR LIMIT_DEG [K [M [BIN [KW]]]]
#
#  1. The solver's own 1σ of every reading comes from `plumb pointing solve` on the same
#     calibrated readings, a second method beside daq's `sigma_arcsec` (which uses each
#     reading's own bins; this check one median noise for all); its (τ, δ) must equal daq's.
#     daq's own σ is used only for the switch's trip margin in the false-alarm band.
#     The noise it is given (--noise-g) is what a live reading carries: the bin's white noise
#     (median standard error of a bin mean, sample spread / sqrt(BIN samples), both sensors) and
#     the pointing fit's residual noise (model.json noise_g) in quadrature, as the demo report
#     does; with the fit's alone, σ leaves out a 0.1 s bin's own noise (4.5e-4 g, 92″).
#  2. Pointing, readings at rest (the true axes moved < 10″ over the bin and over the second
#     before it): error on the sky e = sqrt((Δτ cos δ)² + Δδ²) against the true mean (τ, δ).
#     Pass: RMS(e) <= K · RMS(σ) and every e <= M · σ (defaults K = 2, M = 5). Measured
#     (2026-12-12, with this noise): RMS(e)/RMS(σ) 0.96-1.08 over four quick runs, 0.87 in a
#     full run; worst e/σ 1.68-1.94 (quick, ~800-1800 readings at rest each) and 3.02 (full);
#     K and M are the worst × 1.5 rounded up.
#     Absolute bound (KW, default 99 = off; the demo gives 4): RMS(e) <= KW · RMS(σ_white), the
#     white-noise limit of each reading (its σ with the bins' white noise alone, σ·WHITE/NOISE:
#     the solver's σ is linear in the noise). A σ ratio alone gets easier to pass as the fit
#     gets worse (σ grows with the fit residual); this bound does not. Measured (2026-12-19, two
#     quick runs): 2.00 and 2.60; KW = the worst × 1.5 rounded up.
#  2b. With plumb daq --average (avg_* columns): each averaged solution whose avg_bins tube
#     readings were all at rest, against the mean of the truth over those bins, by the same
#     K and M against its avg_sigma_arcsec (measured 2026-12-17: ratio 1.11, worst 1.62σ in a
#     quick run; 0.95, 2.71σ in a full run, 44.1″ RMS against 129.5″ per bin).
#  3. Horizon flag, every reading: "below" must agree with true altitude < LIMIT outside a
#     band around the limit; no missed or false decisions, and the slew must go truly below
#     the band. The switch (mount/horizon.h) trips when the measured altitude − 3σ < LIMIT and
#     clears when it exceeds LIMIT + 0.5° (hysteresis). So a "missed" reading (truly below,
#     flag ok) needs an error > 3σ: band smear + 3σ; a "false alarm" (truly above, flag below)
#     is one above LIMIT + 0.5° + the switch's own 3σ + 3σ of error: band 0.5° + smear + 3σ +
#     3σ_daq (smear: how far the true altitude moved over the bin; σ_daq: daq's sigma_arcsec of
#     that reading, which its switch used: the reading's own bins' noise, so it varies from
#     reading to reading around the median σ used here).
set -euo pipefail
P=$1; OUT=$2; TUBE=$3; HOUR=$4; LIMIT=$5; K=${6:-2}; M=${7:-5}; BIN=${8:-80}; KW=${9:-99}
LIVE="$OUT/live.csv"; TRUTH="$OUT/truth-scope.csv"
for f in "$LIVE" "$TRUTH" "$OUT/model.json"; do
  [ -s "$f" ] || { echo "check-live: $f missing or empty" >&2; exit 1; }
done
# 1. Tube rows with a solution, each with the hour-axis reading daq paired it with (hour_seq;
# the latest one before it from a daq without that column), as input for plumb pointing solve.
awk -F, -v tube="$TUBE" -v hour="$HOUR" '
  /^#/ { next }
  !hdr { for (i = 1; i <= NF; i++) c[$i] = i; hdr = 1
         for (k = split("node seq cal_x_g cal_y_g cal_z_g ha_deg dec_deg horizon flag sigma_arcsec", need, " "); k > 0; k--)
           if (!(need[k] in c)) { printf "check-live: %s has no column %s (written by plumb daq --model of this version?)\n", FILENAME, need[k] > "/dev/stderr"; bad = 1; exit 1 }
         avg = ("avg_bins" in c)
         print "seq,ax,ay,az,hx,hy,hz,daq_ha,daq_dec,daq_horizon,daq_flag,daq_sigma" \
               (avg ? ",avg_bins,avg_ha,avg_dec,avg_flag,avg_sigma" : ""); next }
  $c["node"] == hour && $c["cal_x_g"] != "" { h = $c["cal_x_g"] "," $c["cal_y_g"] "," $c["cal_z_g"]; hs[$c["seq"]] = h }
  $c["node"] == tube && $c["ha_deg"] != "" && ("hour_seq" in c) { h = ($c["hour_seq"] in hs) ? hs[$c["hour_seq"]] : "" }
  $c["node"] == tube && $c["ha_deg"] != "" && h != "" {
    print $c["seq"] "," $c["cal_x_g"] "," $c["cal_y_g"] "," $c["cal_z_g"] "," h "," \
          $c["ha_deg"] "," $c["dec_deg"] "," $c["horizon"] "," $c["flag"] "," $c["sigma_arcsec"] \
          (avg ? "," $c["avg_bins"] "," $c["avg_ha_deg"] "," $c["avg_dec_deg"] "," $c["avg_flag"] "," $c["avg_sigma_arcsec"] : "") }
' "$LIVE" > "$OUT/live-solve-in.csv"
WHITE=$(awk -F, -v n="$BIN" '/^#/ { next } !hdr { for (i = 1; i <= NF; i++) c[$i] = i; hdr = 1; next }
  $c["sx_g"] != "" { print sqrt(($c["sx_g"] ^ 2 + $c["sy_g"] ^ 2 + $c["sz_g"] ^ 2) / 3 / n) }' "$LIVE" |
  sort -g | awk '{ v[NR] = $1 } END { print NR ? v[int((NR + 1) / 2)] : 0 }')
FIT=$(grep -o '"noise_g": *[0-9.eE+-]*' "$OUT/model.json" | head -n 1 | sed 's/.*: *//')
NOISE=$(awk -v a="$WHITE" -v b="${FIT:-0}" 'BEGIN { printf "%.6g", sqrt(a * a + b * b) }')
echo "noise of a live reading: bin white noise $WHITE g (+) fit residual ${FIT:-0} g = $NOISE g per axis"
# The solver's sigma is linear in the noise it is given (checked: x2 noise gives x2.000 sigma), so
# a reading's white-noise limit is its sigma x WHITE / NOISE.
WFRAC=$(awk -v a="$WHITE" -v b="$NOISE" 'BEGIN { printf "%.6g", (b > 0 ? a / b : 0) }')
"$P" pointing solve --model "$OUT/model.json" --in "$OUT/live-solve-in.csv" --noise-g "$NOISE" \
  --out "$OUT/live-solved.csv" > "$OUT/live-solve.log" 2>&1
# 2, 3. Join with the truth by the tube node's bin seq (the truth's latest row of each seq).
awk -F, -v tube="$TUBE" -v limit="$LIMIT" -v K="$K" -v M="$M" -v KW="$KW" -v wfrac="$WFRAC" '
  function wrap(d) { while (d > 180) d -= 360; while (d <= -180) d += 360; return d }
  function abs(x) { return x < 0 ? -x : x }
  BEGIN { pi = atan2(0, -1); deg = pi / 180; as = 3600 }
  FNR == 1 { file++; have = 0 }
  /^#/ { next }
  !have { delete c; for (i = 1; i <= NF; i++) c[$i] = i; have = 1; next }
  file == 1 {   # truth: motion of each bin, and when the axes last moved
    if ($c["node"] != tube || $c["ha_start_deg"] == "") next
    s = $c["seq"]
    dha = wrap($c["ha_end_deg"] - $c["ha_start_deg"]); ddec = $c["dec_end_deg"] - $c["dec_start_deg"]
    cd = cos($c["dec_end_deg"] * deg)
    mv = sqrt((dha * cd) ^ 2 + ddec ^ 2) * as
    t = $c["t_end_s"] + 0
    if (mv >= 10) last_move = t
    ha[s] = $c["ha_start_deg"] + dha / 2; dec[s] = $c["dec_start_deg"] + ddec / 2
    alt[s] = ($c["alt_start_deg"] + $c["alt_end_deg"]) / 2
    smear[s] = abs($c["alt_end_deg"] - $c["alt_start_deg"])
    rest[s] = (mv < 10 && t - last_move > 1) ? 1 : 0
    next
  }
  {             # the solved live readings
    s = $c["seq"]
    if (!(s in ha)) { notruth++; next }
    n++
    seqs[n] = s
    # The average over the last avg_bins tube readings (plumb daq --average), at rest over the
    # whole window, against the mean of the truth over the same bins.
    if (("avg_bins" in c) && $c["avg_bins"] != "" && $c["avg_flag"] == "ok") {
      k = $c["avg_bins"] + 0; ok = (k >= 1 && k <= n); tha = 0; tdec = 0
      for (j = n - k + 1; ok && j <= n; j++) {
        q = seqs[j]
        if (!rest[q]) ok = 0
        tha += wrap(ha[q] - ha[s]); tdec += dec[q]
      }
      if (ok) {
        tha = ha[s] + tha / k; tdec /= k
        ea = sqrt((wrap($c["avg_ha"] - tha) * cos(tdec * deg)) ^ 2 + ($c["avg_dec"] - tdec) ^ 2) * as
        asig = $c["avg_sigma"] + 0
        am++; ase += ea * ea; ass += asig * asig; abins += k
        if (ea > M * asig) aout++
        if (ea / asig > aworst) aworst = ea / asig
      }
    }
    dd = abs(wrap($c["ha_deg"] - $c["daq_ha"])) + abs($c["dec_deg"] - $c["daq_dec"])
    if (dd * as > maxdiff) maxdiff = dd * as
    sig = $c["sigma_arcsec"] + 0
    # Horizon, every reading.
    band = smear[s] + 3 * sig / as
    below = ($c["daq_horizon"] == "below")
    if (alt[s] < limit - band) { truly_below++; if (!below) missed++ }
    # The switch margin is 3 sigma of the daq solution (its per-reading noise), not of this one.
    if (alt[s] > limit + 0.5 + band + 3 * $c["daq_sigma"] / as && below) false_alarm++
    if (below) tripped++
    # Pointing, readings at rest with an ok solution.
    if (!rest[s] || $c["daq_flag"] != "ok") next
    e = sqrt((wrap($c["ha_deg"] - ha[s]) * cos(dec[s] * deg)) ^ 2 + ($c["dec_deg"] - dec[s]) ^ 2) * as
    m++; se += e * e; ss += sig * sig; sw += (sig * wfrac) ^ 2
    if (e > M * sig) outliers++
    if (e / sig > worst) worst = e / sig
  }
  END {
    if (n == 0) { print "check-live: no live reading matched the truth"; exit 1 }
    rms_e = m ? sqrt(se / m) : 0; rms_s = m ? sqrt(ss / m) : 0
    printf "live readings: %d solved (%d without truth); daq vs pointing solve: max %.3f\"\n", n, notruth + 0, maxdiff
    printf "at rest: %d readings, error RMS %.1f\" against the solver 1-sigma RMS %.1f\" (ratio %.2f, limit %g); worst e/sigma %.2f (limit %g), %d beyond\n", m, rms_e, rms_s, rms_s ? rms_e / rms_s : 0, K, worst, M, outliers + 0
    rms_w = m ? sqrt(sw / m) : 0
    printf "at rest: white-noise limit (the bins own noise alone) RMS %.1f\"; error / limit %.2f (limit %g)\n", rms_w, rms_w ? rms_e / rms_w : 0, KW
    if (am) printf "averaged (daq --average), at rest: %d readings of %.1f bins on average, error RMS %.1f\" against the 1-sigma RMS %.1f\" (ratio %.2f, limit %g); worst e/sigma %.2f (limit %g), %d beyond\n", am, abins / am, sqrt(ase / am), sqrt(ass / am), sqrt(ase / ass), K, aworst, M, aout + 0
    printf "horizon at %g deg: %d readings, %d truly below the band, %d tripped, %d missed, %d false alarms\n", limit, n, truly_below + 0, tripped + 0, missed + 0, false_alarm + 0
    bad = 0
    if (maxdiff > 1) { print "FAIL: daq and pointing solve disagree"; bad = 1 }
    if (m < 10) { print "FAIL: fewer than 10 readings at rest"; bad = 1 }
    if (rms_e > K * rms_s) { print "FAIL: pointing error RMS above K sigma"; bad = 1 }
    if (rms_e > KW * rms_w) { print "FAIL: pointing error RMS above KW times the white-noise limit"; bad = 1 }
    if (outliers > 0) { print "FAIL: readings beyond M sigma"; bad = 1 }
    if (am > 0 && sqrt(ase / am) > K * sqrt(ass / am)) { print "FAIL: averaged pointing error RMS above K sigma"; bad = 1 }
    if (aout > 0) { print "FAIL: averaged readings beyond M sigma"; bad = 1 }
    if (truly_below == 0) { print "FAIL: the slew never went below the limit"; bad = 1 }
    if (missed + false_alarm > 0) { print "FAIL: horizon decisions wrong outside the band"; bad = 1 }
    if (!bad) print "check-live: ok"
    exit bad
  }
' "$TRUTH" "$OUT/live-solved.csv"
