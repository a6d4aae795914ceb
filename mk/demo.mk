# make demo: the whole procedure on the simulator (scripts/demo.sh, docs/demo.md).
# make test: a shortened run of the same, with pass/fail thresholds against truth.
.PHONY: campaign-demo campaign-e2e
DEMO_STEPS += campaign-demo
TEST_STEPS += campaign-e2e

campaign-demo: build
	@bash scripts/demo.sh $(BUILD) demo-out full

campaign-e2e: build
	@bash scripts/demo.sh $(BUILD) $(BUILD)/campaign-e2e quick --max-cal-g 2e-3 --max-pointing-arcsec 1000
