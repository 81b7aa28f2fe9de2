# Parameters of the sim_arm node with their defaults (the same as in
# kdecomp_ros/nodes/sim_arm.py; test/test_ros_edge.py checks they agree).
# Use: --ros-args --params-file config/sim_arm.yaml
sim_arm:
  ros__parameters:
    # Robot: a preset name (config/robots), a DH robot YAML or a URDF file.
    robot: paper5
    # URDF robots: first link of the chain; empty: the URDF root.
    base_link: ''
    # URDF robots: last link of the chain; empty: the only tip below base_link reached through
    # movable joints (fingers make it ambiguous).
    tip_link: ''
    # joint_states published per second (the driver's rate).
    joint_state_rate_hz: 500.0
    # end_effector_pose frames captured per second; 0: one pose with every joint state, with its
    # stamp (no delay, no dropout).
    tracker_rate_hz: 120.0
    # Delay from capture to delivery of a tracker frame, s.
    tracker_delay: 0.008
    # Stamp of a tracker frame: capture (its capture time) or receive (its arrival, tracker_delay
    # later).
    tracker_stamp: receive
    # Fraction of tracker frames lost (occlusion).
    tracker_dropout: 0.03
    # Joints published at 0 after the arm's in joint_states (e.g. a gripper finger).
    extra_joints: []
    # Joint speed toward the target (joint_command or joint_trajectory), rad/s per joint; 0 moves
    # at once.
    max_joint_velocity: 1.0
    # Std of the Gaussian noise on each position axis of end_effector_pose, m.
    position_noise_std: 0.0
    # Std of the random rotation (per axis) applied to end_effector_pose, rad.
    orientation_noise_std: 0.0
    # Tool translation added in the last frame, xyz in m (settable at run time).
    tool_offset: [0.0, 0.0, 0.0]
    # Encoder offsets, rad: one per joint or one for all; the pose seen at reported q is K(q +
    # offset) (settable at run time).
    encoder_offset: [0.0]
    # Seed of the pose noise.
    seed: 0
    # frame_id of end_effector_pose and fk_answer.
    base_frame: base
    # Executor that spins the node: events (rclpy.experimental.EventsExecutor, ~20 us per
    # message) or single (SingleThreadedExecutor, ~110 us per message).
    executor: events
