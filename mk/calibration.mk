# Calibration (src/sensor, plumb calibrate / plumb apply): the interim demo step.
# Simulates a paper-profile unit on both rigs, calibrates it with the command line, applies
# the calibration, then measures its accuracy against the simulator's truth on held-out
# noise-free points (calibration_bench --quick). About half a minute.
# Not part of `make demo` (which runs the whole procedure, mk/demo.mk): run `make calibration-demo`.

.PHONY: calibration-demo
calibration-demo: build
	@cmake --build $(BUILD) -j $(JOBS) --target calibration_bench
	@echo "== calibration demo: simulate, calibrate, apply, check against truth"
	@d=$(BUILD)/demo-calibration; mkdir -p $$d && \
	$(BUILD)/plumb simulate sphere --points 10000 --seed 7 --out $$d/sphere.csv --truth $$d/sphere_truth.csv && \
	$(BUILD)/plumb simulate circles --points 720 --seed 7 --out $$d/circles.csv --truth $$d/circles_truth.csv && \
	$(BUILD)/plumb calibrate --sphere $$d/sphere.csv --circles $$d/circles.csv --out $$d/cal.json && \
	$(BUILD)/plumb apply --cal $$d/cal.json --in $$d/sphere.csv --out $$d/sphere_calibrated.csv && \
	$(BUILD)/bench/calibration_bench --quick
