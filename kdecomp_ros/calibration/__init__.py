"""ROS-free calibration session pieces: pairing, time offset, settling, stale tracker."""
