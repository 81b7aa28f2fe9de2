"""
Messages <-> NumPy: stamps as integer nanoseconds, poses as 4x4 transforms (core.se3).

The readers (`stamp_ns`, `pose_arrays`) are ROS-free and live in calibration.fields; they
are re-exported here beside the builders that need the message classes.
"""

from typing import Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
import numpy as np

from ..calibration.fields import pose_arrays, stamp_ns
from ..core.se3 import matrix_from_pose, pose_from_matrix

__all__ = ['matrices_from_pose_values', 'matrices_from_poses', 'matrix_from_pose_msg',
           'pose_arrays', 'pose_msgs_from_matrices', 'pose_stamped', 'stamp_from_ns', 'stamp_ns']


def stamp_from_ns(ns: int) -> Time:
    """Return integer nanoseconds as a builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def pose_msgs_from_matrices(T: np.ndarray) -> list:
    """
    Convert transforms (N, 4, 4) to N geometry_msgs/Pose (quaternion x, y, z, w).

    One transform (every answer of the learner) takes the scalar quaternion path of
    core.se3 (Python floats): the batch path's ~20 NumPy calls cost more than the math.
    """
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    pairs = [pose_from_matrix(T[0])] if len(T) == 1 else zip(*pose_from_matrix(T))
    out = []
    for p, q in pairs:
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = p.tolist()
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = q.tolist()
        out.append(pose)
    return out


def pose_stamped(T: np.ndarray, stamp: int, frame_id: str) -> PoseStamped:
    """Return the transform T (4, 4) as a PoseStamped stamped `stamp` (ns) in `frame_id`."""
    msg = PoseStamped(pose=pose_msgs_from_matrices(T[None])[0])
    msg.header.stamp = stamp_from_ns(stamp)
    msg.header.frame_id = frame_id
    return msg


def matrices_from_poses(poses: Sequence[Pose]) -> np.ndarray:
    """Convert N geometry_msgs/Pose to transforms (N, 4, 4), normalising quaternions."""
    return matrices_from_pose_values(*pose_arrays(poses))


def matrices_from_pose_values(positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
    """Convert positions (N, 3) and quaternions (N, 4: x y z w) to transforms (N, 4, 4)."""
    if not len(positions):
        return np.zeros((0, 4, 4))
    quats = quats / np.linalg.norm(quats, axis=1, keepdims=True)
    return matrix_from_pose(positions, quats)


def matrix_from_pose_msg(pose: Pose) -> np.ndarray:
    """Convert one geometry_msgs/Pose to a (4, 4) transform."""
    return matrices_from_poses([pose])[0]
