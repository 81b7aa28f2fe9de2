# Parameters of the learner node with their defaults (the same as in
# kdecomp_ros/nodes/learner.py; test/test_ros_edge.py checks they agree).
# Use: --ros-args --params-file config/learner.yaml
learner:
  ros__parameters:
    # Online learning: concurrent (Algorithm 3), n2_only, n1_only or frozen (settable at run time).
    mode: concurrent
    # Chain learner: psom, gmm, trig (gmm learns offline only, so needs mode frozen).
    learner_type: psom
    # Number of chains d of the decomposition.
    chains: 2
    # Offline grid: nodes per joint, one value for all joints or one per joint.
    grid: [5]
    # Grid node spacing: chebyshev or equidistant.
    node_spacing: chebyshev
    # Online rate per chain; empty: the core defaults (1/d each when concurrent, 1 for the learning
    # chain otherwise) (settable at run time).
    learning_rate: []
    # Learn the rigid transforms at the learning chains' ends, their joints' offsets and the
    # pairs' lag first, the chains' weights only after a shift those leave unexplained
    # (core/deformation_layer.py), in every mode; false: the weights alone.
    deformation_layer: true
    # The poses' rotation noise per axis, rad, beside the 1 mm the learner assumes on their
    # positions: the tracker's orientation std times 1 mm over its position std (0.25 deg: 0.05 deg
    # at 0.2 mm). The deformation layer weights a pose's rotation by it (core.online.pose_noise).
    tracker_orientation_noise: 0.0044
    # Reference configuration of Algorithms 1-2, rad, one per joint; empty: the middle of every
    # joint range.
    reference: []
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
    # Lower ends of the calibration workspace, rad (m for a prismatic joint), inside the URDF
    # limits; empty: the URDF limits (a continuous joint needs a workspace).
    joint_lower: []
    # Upper ends of the calibration workspace, rad (m for a prismatic joint), inside the URDF
    # limits; empty: the URDF limits.
    joint_upper: []
    # Joint states further than this outside the calibration workspace are refused (out_of_range),
    # rad.
    joint_range_margin: 0.1
    # Model file (.npz): loaded at start when it exists, written by ~/save_model; empty: none.
    model_path: ''
    # Pairing of a joint_states / end_effector_pose pair: end_effector_pose stamp minus its capture
    # time (positive when the tracker stamps on arrival), s; the joints are interpolated at stamp -
    # offset.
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
    # Expected frame_id of end_effector_pose; frame of predicted_pose and fk_answer.
    base_frame: base
    # Largest | |quaternion| - 1 | accepted.
    quaternion_tolerance: 0.001
    # Refine pose_time_offset online against the model once trained; the estimate is used only once
    # it is confident.
    estimate_time_offset: true
    # Until the time offset estimate is confident, a moving pair whose residual a tracker lag up
    # to this could explain is not learned (held_for_time_offset), s.
    max_tracker_lag: 0.025
    # Most predicted_pose answers per second (0: every joint state; the newest of those that
    # arrived together when behind).
    predicted_pose_rate_hz: 0.0
    # When behind, the joint states of a drained batch published within this many s of its newest
    # are answered too, oldest first (0: the newest only; ignored with predicted_pose_rate_hz); the
    # older ones are skipped. Publication times are the publisher's (DDS source timestamps), so a
    # late driver's burst is not shed.
    answer_window: 0.003
    # Pairs learned per second at most, by their stamps: a faster tracker is thinned evenly to it
    # (pairs_thinned). Online learning counts its memory, anchor and probation in samples, measured
    # at 117 Hz (docs/LEARNERS.md); 0: every pair.
    max_learn_rate_hz: 120.0
    # Pairs waiting to be learned, at most: when more complete at once (the learner was behind)
    # the oldest are skipped (poses_skipped).
    learn_buffer: 50
    # Where the concurrent refits of the replay memory run: sliced (on a copy, a slice of a few ms
    # per learned pair, its correction applied when done: deterministic, and no answer waits for a
    # whole refit; the opened deformation layer's refits are sliced too, else whole), process (on
    # a copy in a worker process at idle CPU priority: takes the refits off the node, but on 2
    # shared cores it measured a worse p99 latency, docs/BENCHMARKS.md) or in_place (holds the
    # answers for the whole refit, ~100 ms for paper5 PSOM).
    refits: sliced
    # Where online learning runs: in_node (on the thread that answers, a few pairs per batch) or
    # process (a worker process of its own, refits in place: no answer waits for learning; the node
    # predicts with the weights it last reported, a few ms old; refits is then unused).
    learning: in_node
    # No end_effector_pose for this long while joint states arrive is a WARN (tracker_silent), s.
    tracker_timeout: 1.0
    # Offline phase: a target is reached when every joint stays this close to it for settle_time,
    # rad (real arms: docs/REAL_ROBOT.md).
    settle_tolerance: 0.0001
    # Offline phase: how long the joints must stay within settle_tolerance; the poses captured
    # meanwhile are averaged, s.
    settle_time: 0.3
    # Offline phase: fewest poses in the settled window of an observation.
    settle_poses: 5
    # Offline phase: longest wait for a settled observation of one target (retried once), s.
    settle_timeout: 5.0
    # Offline phase targets: joint_state (sensor_msgs/JointState on joint_command) or
    # joint_trajectory (one-point trajectory_msgs/JointTrajectory on joint_trajectory, as a
    # joint_trajectory_controller takes it).
    command_type: joint_state
    # joint_trajectory commands: time_from_start is the largest joint move over this speed, rad/s.
    command_speed: 0.5
    # Offline phase: seed of the random configurations a training recipe visits.
    seed: 0
    # IK on ~/ik_goal: damped-least-squares restarts (the first from the newest joint state).
    ik_restarts: 8
    # IK: weight of the orientation error, m/rad (0: position only).
    ik_orientation_weight: 0.5
    # IK: a solution whose model position residual exceeds this (m) is answered as the best found
    # and logged as unreachable.
    ik_tolerance: 0.0001
    # Period of the /diagnostics status, s.
    diagnostics_period: 1.0
    # Executor that spins the node: events (rclpy.experimental.EventsExecutor, ~20 us per
    # message) or single (SingleThreadedExecutor, ~110 us per message).
    executor: events
