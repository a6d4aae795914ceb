# Status/Result, the units (core/units.h) and the rotation helpers of core/rotation.h (on Eigen).
plumb_module(NAME core DEPS Eigen3::Eigen)
