"""
Readers of message fields, ROS-free: stamps as integer nanoseconds, poses as arrays.

Duck-typed on the field names of builtin_interfaces/Time and geometry_msgs/Pose, so the
same code reads rclpy messages live and the messages rosbags deserialises from a bag.
"""

from typing import Sequence, Tuple

import numpy as np

__all__ = ['pose_arrays', 'stamp_ns']


def stamp_ns(stamp) -> int:
    """Return a header stamp as integer nanoseconds (exact: equal stamps compare equal)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def pose_arrays(poses: Sequence) -> Tuple[np.ndarray, np.ndarray]:
    """Return positions (N, 3) and quaternions (N, 4, x y z w) of a sequence of poses."""
    positions = np.array([[p.position.x, p.position.y, p.position.z] for p in poses],
                         dtype=float).reshape(-1, 3)
    quats = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
                      for p in poses], dtype=float).reshape(-1, 4)
    return positions, quats
