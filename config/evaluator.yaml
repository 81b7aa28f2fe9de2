# Parameters of the evaluator node with their defaults (the same as in
# kdecomp_ros/nodes/evaluator.py; test/test_ros_edge.py checks they agree).
# Use: --ros-args --params-file config/evaluator.yaml
evaluator:
  ros__parameters:
    # Number of uniform random test configurations.
    test_size: 1000
    # Seed of the test set.
    seed: 0
    # fk_query topic of the ground truth; answers are read from its sibling fk_answer.
    ground_truth_query: sim_arm/fk_query
    # fk_query topic of the learned model; answers are read from its sibling fk_answer.
    model_query: learner/fk_query
    # Seconds between test-set evaluations.
    period: 1.0
    # URDF text of the robot; empty: from the robot_description topic (as robot_state_publisher and
    # sim_arm publish it), waited for.
    robot_description: ''
    # URDF robots: first link of the chain; empty: the URDF root.
    base_link: ''
    # URDF robots: last link of the chain; empty: the only tip below base_link reached through
    # movable joints (fingers make it ambiguous).
    tip_link: ''
    # Expected joints of the chain, base to tip (a check); empty: from the description.
    joint_names: []
    # Lower ends of the calibration workspace of the test set, rad (m for a prismatic joint),
    # inside the URDF limits; empty: the URDF limits (a continuous joint needs a workspace).
    joint_lower: []
    # Upper ends of the calibration workspace of the test set, rad (m for a prismatic joint),
    # inside the URDF limits; empty: the URDF limits.
    joint_upper: []
    # rosbag2 directory whose joint_states/end_effector_pose pairs are the test set and ground
    # truth; empty: random test set and ground_truth_query.
    test_set_bag: ''
    # Pairs of the online (prequential) error window.
    online_window: 200
    # Mean position error from which the level is WARN, mm.
    warn_mm: 1.0
    # Mean position error from which the level is ERROR, mm.
    error_mm: 10.0
    # Mean orientation error from which the level is WARN, deg.
    warn_deg: 1.0
    # Mean orientation error from which the level is ERROR, deg.
    error_deg: 5.0
    # Pairing of a test_set_bag joint_states / end_effector_pose pair: end_effector_pose stamp
    # minus its capture time (positive when the tracker stamps on arrival), s; the joints are
    # interpolated at stamp - offset.
    pose_time_offset: 0.0
    # Pairing: largest gap between the two joint states bracketing a pose, s.
    max_joint_state_gap: 0.2
    # Pairing: a pose not bracketed by joint states this long after its arrival is dropped
    # (counted), s.
    pair_timeout: 0.5
    # Joint states implying a speed above this against the previous one are refused (joint_speed),
    # rad/s: one value or one per joint; at most 2x the velocity limits the robot description
    # states.
    max_joint_speed: [10.0]
    # Stamps further ahead of the node clock are refused, s.
    max_future_stamp: 1.0
    # A stamp this much before the last one of its stream is a clock restart (new epoch, no pair
    # across it), not an out-of-order message, s; 0: refuse every backward stamp.
    clock_jump_threshold: 1.0
    # Expected frame_id of end_effector_pose and of the bag poses.
    base_frame: base
    # Largest | |quaternion| - 1 | accepted.
    quaternion_tolerance: 0.001
    # Executor that spins the node: events (rclpy.experimental.EventsExecutor, ~20 us per
    # message) or single (SingleThreadedExecutor, ~110 us per message).
    executor: events
