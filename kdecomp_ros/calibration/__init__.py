"""ROS-free calibration session: what the learner and evaluator nodes decide without rclpy."""
