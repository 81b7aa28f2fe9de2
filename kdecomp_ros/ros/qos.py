"""
The QoS profile of every topic of the graph, in one place (documented in docs/ROS.md).

* SAMPLES (`joint_states`, `end_effector_pose`, `~/predicted_pose`): reliable, volatile,
  keep last 200.  The learner must not lose samples, and matching needs both halves of a
  pair; 200 covers 0.2 s of backlog at 1 kHz.  (A sensor-data, best-effort profile would
  silently drop samples under load.)
* COMMAND (`joint_command`): reliable, keep last 10.  Only the newest target matters, but a
  command must not be lost.
* QUERY (`~/fk_query`, `~/fk_answer`): reliable, keep last 10: a lost answer would show as a
  stale evaluation.
* DIAGNOSTICS (`/diagnostics`): reliable, keep last 10, as diagnostic_aggregator expects.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['COMMAND', 'DIAGNOSTICS', 'QUERY', 'SAMPLES']


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


SAMPLES = _reliable(200)
COMMAND = _reliable(10)
QUERY = _reliable(10)
DIAGNOSTICS = _reliable(10)
