# make demo: the whole procedure on the simulator (scripts/demo.sh, docs/demo.md).
# make test: a shortened run of the same, with pass/fail thresholds against truth: measured
# over four quick runs (2026-12-12, docs/demo.md "End-to-end test"), worst × 1.5 rounded up:
# held-out calibration RMS worst 1.02e-3 g -> 1.6e-3; pointing while tracking worst 457" -> 700";
# held-out direction error (after the frame rotation) worst 385" over two quick runs
# (2026-12-19) -> 600".
# The live-solution check (scripts/check_live.sh, K = 2, M = 5) is part of the same run.
# Resumes (scripts/demo.sh): the run injects one fault, sensor node 11 off the held-out rig's
# bus from 20 s to 60 s of simulated time (E2E_VANISH), and is strict: it fails when a campaign
# is resumed after a failure that fault does not account for, or when the fault made nothing
# fail. The count is printed at the end and in timing.txt.
.PHONY: campaign-demo campaign-e2e
DEMO_STEPS += campaign-demo
TEST_STEPS += campaign-e2e

campaign-demo: demo-build
	@bash scripts/demo.sh $(BUILD) demo-out full

E2E_VANISH ?= heldout:11:20:40
campaign-e2e: build
	@PLUMB_DEMO_STRICT=1 PLUMB_DEMO_VANISH="$(E2E_VANISH)" \
	  bash scripts/demo.sh $(BUILD) $(BUILD)/campaign-e2e quick --max-cal-g 1.6e-3 --max-cal-arcsec 600 \
	  --max-pointing-arcsec 700
