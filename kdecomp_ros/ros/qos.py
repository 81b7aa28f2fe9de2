"""
The QoS profile of every topic of the graph, in one place (documented in docs/ROS.md).

* SAMPLES (publishers of `joint_states`, `end_effector_pose`, `~/predicted_pose`): reliable,
  volatile, keep last 200.  A reliable publisher matches both reliable and best-effort
  subscriptions (ros2 bag, RViz, ours), and loses nothing a reliable subscriber wants.
* SAMPLE_SUBSCRIPTION (the learner's and evaluator's subscriptions to samples): best
  effort, volatile, keep last 1000.  A best-effort subscription matches reliable and
  best-effort publishers alike, while a reliable one never matches a best-effort publisher:
  the common mocap driver (vrpn_mocap) and many camera trackers publish best effort (sensor
  data), and nothing would arrive.  Depth 1000 holds 1 s of backlog at 1 kHz (a Franka's
  joint_states), so a busy executor does not drop states that bracket a pose.  Delivery from
  a reliable publisher is then best effort; the pairing tolerates a lost sample (the pose is
  interpolated between the neighbours, or dropped and counted).
* COMMAND (`joint_command`): reliable, keep last 10.  Only the newest target matters, but a
  command must not be lost.
* QUERY (`~/fk_query`, `~/fk_answer`): reliable, keep last 10: a lost answer would show as a
  stale evaluation.
* DIAGNOSTICS (`/diagnostics`): reliable, keep last 10, as diagnostic_aggregator expects.
* DESCRIPTION (`robot_description`, publisher and subscriptions): reliable, transient local,
  keep last 1, as robot_state_publisher publishes it: a node started later still gets the
  description published once at the robot's start.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['COMMAND', 'DESCRIPTION', 'DIAGNOSTICS', 'QUERY', 'SAMPLE_SUBSCRIPTION', 'SAMPLES']


def _profile(depth: int, reliability: ReliabilityPolicy,
             durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


SAMPLES = _profile(200, ReliabilityPolicy.RELIABLE)
SAMPLE_SUBSCRIPTION = _profile(1000, ReliabilityPolicy.BEST_EFFORT)
COMMAND = _profile(10, ReliabilityPolicy.RELIABLE)
QUERY = _profile(10, ReliabilityPolicy.RELIABLE)
DIAGNOSTICS = _profile(10, ReliabilityPolicy.RELIABLE)
DESCRIPTION = _profile(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
