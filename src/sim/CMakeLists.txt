# Physics of the sensor (MMA8453Q unit), the calibration rigs and the telescope.
plumb_module(NAME sim DEPS plumb_core plumb_io Eigen3::Eigen)
if(TARGET plumb_mount)
  target_link_libraries(plumb_sim PUBLIC plumb_mount)
endif()
