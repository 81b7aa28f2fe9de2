"""
The calibration session, ROS-free: what the learner node does, without rclpy.

`session.CalibrationSession` owns the decomposition and everything done with it between the
streams and the model (pairing, learning, the offline phase, queries, model files, status
counters); `validation`, `stamp_sync`, `offline_phase`, `fields` and `bag_test_set` are its
parts, tested without a graph.
"""
