"""Recording and reading rosbag2 MCAP bags (rosbags library, no rclpy)."""
