# make demo: the whole procedure on the simulator (scripts/demo.sh, docs/demo.md).
# make test: a shortened run of the same, with pass/fail thresholds against truth: measured
# over four quick runs (2026-12-12, docs/demo.md "End-to-end test"), worst × 1.5 rounded up:
# held-out calibration RMS worst 1.02e-3 g -> 1.6e-3; pointing while tracking worst 457" -> 700".
# The live-solution check (scripts/check_live.sh, K = 2, M = 5) is part of the same run.
.PHONY: campaign-demo campaign-e2e
DEMO_STEPS += campaign-demo
TEST_STEPS += campaign-e2e

campaign-demo: build
	@bash scripts/demo.sh $(BUILD) demo-out full

campaign-e2e: build
	@bash scripts/demo.sh $(BUILD) $(BUILD)/campaign-e2e quick --max-cal-g 1.6e-3 --max-pointing-arcsec 700
