"""
The grid observations of a recorded offline phase, found in a bag by their settled targets.

The learner's offline phase (calibration/offline_phase.py) commands every configuration of
Algorithms 1-2 in turn and takes the pose once the joints have settled at it
(settling.SettleDetector).  A bag recorded meanwhile holds those settled windows: for each
configuration the offline recipe asks for, the joint states within the settle tolerance of
it form runs in time, and the first run that the learner's SettleDetector accepts (long
enough, with enough poses) gives the observation, averaged over the whole run.  Normal
motion does not stop within a tenth of a milliradian of a grid node in every joint, so only
the phase's visits count.

`RecordedPhaseArm` is a core `Arm` serving those observations, so the offline recipe
(`recipes.train_offline`) trains on the bag exactly as it trained live.  The settled joints
miss their node by the controller's residual: with a model's derivative the pose is moved
to the node to first order (settling.correct_to_node), without one it is taken as measured
and the largest residual is reported.
"""

from typing import Callable, Dict, List, Optional, Tuple

import numpy as np
from scipy.spatial import cKDTree

from .bag_pairs import RecordedStreams
from .bag_test_set import BagError
from .settling import correct_to_node, Observation, SettleConfig, SettleDetector

__all__ = ['MissingObservations', 'RecordedPhaseArm', 'settled_observation']

# q (n,) -> dT/dq_j (n, 4, 4) of a kinematic model at q
Derivative = Callable[[np.ndarray], np.ndarray]


class MissingObservations(BagError):
    """The bag has no settled observation of some configurations the recipe needs."""


def _runs(indices: np.ndarray) -> List[Tuple[int, int]]:
    """Return the runs [start, stop) of consecutive integers in sorted `indices`."""
    if not len(indices):
        return []
    breaks = np.flatnonzero(np.diff(indices) != 1)
    starts = np.concatenate([[0], breaks + 1])
    stops = np.concatenate([breaks + 1, [len(indices)]])
    return [(int(indices[a]), int(indices[b - 1]) + 1) for a, b in zip(starts, stops)]


def settled_observation(streams: RecordedStreams, tree: cKDTree, node: np.ndarray,
                        settle: SettleConfig, time_offset_ns: int) -> Optional[Observation]:
    """
    Return the first settled observation of `node` in the streams, or None.

    `tree` indexes the joint states (streams.q) in the max norm.  Each run of joint states
    within the tolerance is given, with the poses captured during it, to a SettleDetector
    waiting for `node`, as the learner's offline phase does live.
    """
    near = np.sort(tree.query_ball_point(node, settle.tolerance, p=np.inf))
    captured = streams.pose_stamps - time_offset_ns
    for start, stop in _runs(near):
        detector = SettleDetector(settle, time_offset_ns)
        detector.start(node)
        for stamp, q in zip(streams.joint_stamps[start:stop], streams.q[start:stop]):
            detector.add_joint_state(int(stamp), q)
        first, last = np.searchsorted(captured, [streams.joint_stamps[start],
                                                 streams.joint_stamps[stop - 1]],
                                      side='left')
        for stamp, T in zip(streams.pose_stamps[first:last + 1], streams.T[first:last + 1]):
            detector.add_pose(int(stamp), T)
        observation = detector.observation()
        if observation is not None:
            return observation
    return None


class RecordedPhaseArm:
    """An `Arm` whose observations are the settled windows of a recorded offline phase."""

    def __init__(self, streams: RecordedStreams, settle: SettleConfig,
                 time_offset_ns: int = 0, derivative: Optional[Derivative] = None):
        self.streams = streams
        self.settle = settle
        self.time_offset_ns = int(time_offset_ns)
        self.derivative = derivative
        self._tree = cKDTree(streams.q)
        self._found: Dict[bytes, Optional[Observation]] = {}
        self.samples = 0
        self.largest_residual = 0.0
        self.window_ns = (None, None)      # first and last settled window used

    def find(self, q: np.ndarray) -> List[Optional[Observation]]:
        """Return the settled observation of each configuration of q (N, n), None if none."""
        out = []
        for node in np.atleast_2d(np.asarray(q, dtype=float)):
            key = node.tobytes()
            if key not in self._found:
                self._found[key] = settled_observation(self.streams, self._tree, node,
                                                       self.settle, self.time_offset_ns)
            out.append(self._found[key])
        return out

    def require(self, q: np.ndarray) -> None:
        """Raise MissingObservations unless every configuration of q has an observation."""
        missing = [node for node, found in zip(q, self.find(q)) if found is None]
        if missing:
            raise MissingObservations(
                f'no settled observation of {len(missing)} of the {len(q)} configurations '
                f'of the offline phase (e.g. {np.round(missing[0], 4).tolist()}, within '
                f'{self.settle.tolerance:g} rad for {self.settle.settle_time:g} s with '
                f'{self.settle.settle_poses} poses): the bag holds no recorded offline phase '
                'of this grid')

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Return the recorded pose of every configuration of q (N, n), at its node."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        self.require(q)
        poses = []
        for node, observation in zip(q, self.find(q)):
            self.samples += 1
            start, end = self.window_ns
            self.window_ns = (observation.start_ns if start is None else
                              min(start, observation.start_ns),
                              observation.end_ns if end is None else max(end, observation.end_ns))
            if self.derivative is not None:
                poses.append(correct_to_node(observation, node, self.derivative(observation.q)))
                continue
            residual = float(np.max(np.abs(observation.q - node)))
            self.largest_residual = max(self.largest_residual, residual)
            poses.append(observation.T)
        return np.stack(poses)
