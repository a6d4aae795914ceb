# Pointing (src/mount, src/astro, plumb pointing): the demo step.
# The simulated paper telescope (φ = 47.9°, Eq. 34, Eqs. 39-44, two sensors): 23 reference
# positions from astrometry (J2000 places + UTC, through ERFA), the fit, then 2000 held-out
# binned readings solved and compared with the simulator's truth, and the horizon switch.
# A few seconds.
# Not part of `make demo` (which runs the whole procedure, mk/demo.mk): run `make pointing-demo`.

.PHONY: pointing-demo
pointing-demo: build
	@echo "== pointing demo: simulate references, fit the mount model, solve held-out readings"
	@d=$(BUILD)/demo-pointing; mkdir -p $$d && \
	$(BUILD)/plumb pointing simulate --kind obs --count 23 --seed 11 --site 19.894,47.9,940 \
	  --out $$d/obs.csv && \
	$(BUILD)/plumb pointing fit --latitude 47.9 --obs $$d/obs.csv --site 19.894,47.9,940 \
	  --out $$d/model.json && \
	$(BUILD)/plumb pointing simulate --kind readings --count 2000 --seed 12 --noise-g 2e-4 \
	  --out $$d/readings.csv && \
	$(BUILD)/plumb pointing solve --model $$d/model.json --in $$d/readings.csv \
	  --out $$d/solved.csv --noise-g 2e-4 && \
	awk -F, '/^#/ {next} !h {for (i = 1; i <= NF; i++) c[$$i] = i; h = 1; next} \
	  $$c["flag"] == "ok" { pi = atan2(0, -1); dh = $$c["ha_deg"] - $$c["true_ha_deg"]; \
	    if (dh > 180) dh -= 360; if (dh < -180) dh += 360; \
	    e1 += (dh * cos($$c["true_dec_deg"] * pi / 180))^2; \
	    dd = $$c["dec_deg"] - $$c["true_dec_deg"]; if (dd > 180) dd -= 360; if (dd < -180) dd += 360; \
	    e2 += dd^2; s += $$c["sigma_arcsec"]^2; n++ } \
	  END { f = "solved %d rows flagged ok: RMS error vs truth HA*cos(dec) %.1f\", dec %.1f\";"; \
	    printf f " predicted 1-sigma %.1f\"\n", n, 3600 * sqrt(e1 / n), 3600 * sqrt(e2 / n), \
	    sqrt(s / n) }' \
	  $$d/solved.csv && \
	$(BUILD)/plumb pointing horizon --model $$d/model.json --in $$d/readings.csv --limit 25 \
	  --slew-rate 2 --lever-arm 3 --out $$d/horizon.csv
