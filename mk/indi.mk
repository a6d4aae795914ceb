# INDI driver: `make demo` shows indi_plumb under indiserver in simulation mode, and its horizon
# limit aborting indi_simulator_telescope.
# (Its tests, including the indiserver ones, run in ctest as plumb_indi_test.)
.PHONY: indi-demo
DEMO_STEPS += indi-demo
indi-demo: demo-build
	@bash src/indi/indi_demo.sh $(BUILD)
