# Rig geometry: what the real calibration rigs and the simulated ones share (the meshes of
# directions, the ideal kinematics of the two-axis differential, the holder's attitudes). The
# campaign planner drives real rigs with it; src/sim builds its imperfect rigs on it.
plumb_module(NAME rig DEPS plumb_core Eigen3::Eigen)
