# The equatorial mount: model (Eqs. 19-31), pointing fit (Sec. 4.3), inversion and horizon
# limit (Sec. 4.4). Pure computation. The pointing fit solves with Ceres (automatic
# derivatives, fit.cc only). The tests and benchmarks use the simulated telescope (src/sim),
# defined after this module; the generator expression resolves at generate time.
plumb_module(NAME mount DEPS plumb_core Eigen3::Eigen nlohmann_json::nlohmann_json Ceres::ceres
             TEST_DEPS $<TARGET_NAME_IF_EXISTS:plumb_sim>)
