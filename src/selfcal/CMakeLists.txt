# Self-calibration on the mount (issue 14; docs/calibration.md, "Self-calibration on the
# mount"): one mount campaign in, the tube sensor's calibration, the hour-axis sensor's model
# of τ and the pointing model out. Pure computation over the sensor and mount fits. The tests
# and the benchmark simulate campaigns with the simulated telescope and sensors (src/sim) at
# the poses of the campaign's own plan (src/campaign).
plumb_module(NAME selfcal DEPS plumb_core plumb_io plumb_sensor plumb_mount Eigen3::Eigen
             nlohmann_json::nlohmann_json
             TEST_DEPS $<TARGET_NAME_IF_EXISTS:plumb_sim> $<TARGET_NAME_IF_EXISTS:plumb_campaign>)
