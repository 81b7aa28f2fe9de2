"""kdecomp_ros: model-free kinematic recalibration by kinematics decomposition."""
