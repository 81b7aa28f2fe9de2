"""
The ROS edge of kdecomp_ros: message conversion, QoS, params, spinning, diagnostics.

Only rclpy glue between messages and the ROS-free layers (kdecomp_ros.calibration for the
session, its checks and pairing; kdecomp_ros.contract for names).  The modules that do not
need a running node (conversions, params checks, fk_query messages) are tested without one.
"""
