"""
The ROS edge of kdecomp_ros: message conversion, validation, synchronisation, QoS, params.

Everything here is thin glue between rclpy messages and the ROS-free core; the modules that
do not need a running node (conversions, validation, sync, params checks, ros_arm) are
tested without one.
"""
