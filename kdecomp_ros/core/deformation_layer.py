"""
The few numbers a robot's kinematics drifts by, estimated beside the learned chains.

A tool taken into the hand, an encoder re-zeroed, the robot's base (or the tracker's world
frame) moved, a link shifted where two chains meet: each changes the whole map by a handful
of numbers, a rigid transform at a chain end or an offset at a joint.  The chains' weights
can express every one of them, but a correction of the weights learned from a trajectory
reaches only where the arm went: on ur5 (trig, tool +0.1 m, n2_only, 10,000 trajectory
samples) even the least-squares fit of the whole stream is 2.96x its i.i.d. figure
(benchmarks/trajectory_bound.py).  A transform or an offset learned from the same samples
is right everywhere.

The parameters: at each of the d + 1 *places* of a decomposition (0: before chain 0, the
base; k: between chains k - 1 and k; d: after the last, the tool) a twist (rotation,
translation: 6 numbers), and an offset per joint.  Only those a learning chain can take are
estimated: the places next to a learning chain and the joints of learning chains.  An
error-state Kalman filter: the composed pose residual e = T - N_1 ... N_d is linear in a
small change dx of them, e = J dx + noise, J from the chain outputs at q (Pre G Post for a
twist at a place, the model's Jacobian for a joint); dx = K e, P <- P - K J P, then
P <- (1 - a) P + a P0 (bounded as the weights' covariance is).  Each increment is *baked*
into the learning chains' weights at once and exactly (`Bake`): a twist as X @ N_j or
N_j @ X, an offset as N_j(q + delta) (the chains' shifted_weights), so the model stays
N_1 ... N_d for everything else (predictions, IK, model files) and x is 0 again.
"""

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .decomposition import compose, Decomposition
from .learner import flatten_poses
from .se3 import exp_twist

__all__ = ['Bake', 'DeformationLayer', 'gauge_configurations', 'TWIST']

TWIST = 6                   # numbers of a rigid transform's change (rotation, translation)
# A direction of the parameters whose pose change is below this share of the largest one's
# (singular values of the Jacobian over many configurations) changes nothing a robot can:
# joint 1's offset against a base rotation about its axis, and the like (free_directions).
# PSOM: such directions are 2e-4 to 2e-3 of the largest, the next 0.07 or more (paper5,
# paper8, ur5, puma560, each with the nodes its ranges need; benchmarks/layer_fit.py).
GAUGE_TOLERANCE = 1e-2
# Below this share a direction changes the model by rounding alone (trig: 1e-12 and less).
ROUNDING = 1e-9
# How many configurations over the joints' ranges they are found at (gauge_configurations).
GAUGE_CONFIGURATIONS = 64


def _generators() -> np.ndarray:
    """Return the 6 se(3) generators (6, 4, 4): rotations about x, y, z, then translations."""
    G = np.zeros((TWIST, 4, 4))
    for axis in range(3):
        b, c = (axis + 1) % 3, (axis + 2) % 3
        G[axis, c, b], G[axis, b, c] = 1.0, -1.0
        G[3 + axis, axis, 3] = 1.0
    return G


_G = _generators()


def gauge_configurations(decomp: Decomposition) -> np.ndarray:
    """
    Return the configurations (GAUGE_CONFIGURATIONS, n) the free directions are found at.

    12 pose numbers each, so 64 give 768 rows for at most 6 (d + 1) + n numbers.  Uniform
    over the joints' ranges, seeded: the same for the learner and the benchmarks.
    """
    return np.random.default_rng(0).uniform(decomp.lower, decomp.upper,
                                            (GAUGE_CONFIGURATIONS, len(decomp.lower)))


@dataclass(frozen=True)
class Bake:
    """
    What one increment does to learning chain `chain`: left @ N(q + offset) @ right.

    A twist at the chain's start (left), one at its end (right) and its joints' offsets in
    one bake: they commute (a transform acts on each node's value, a shift across the
    nodes, and the constant function a left translation goes through shifts to itself), so
    one pass over the weights takes them all.
    """

    chain: int
    left: Optional[np.ndarray] = None       # (4, 4)
    right: Optional[np.ndarray] = None      # (4, 4)
    offset: Optional[np.ndarray] = None     # (k,), one per joint of the chain


class DeformationLayer:
    """The layout of the parameters of a decomposition, their Jacobian and their bakes."""

    def __init__(self, decomp: Decomposition, prior_std: float, max_lag: float):
        self.d = decomp.d
        self.slices = list(decomp.slices)
        self.n_joints = decomp.n_joints
        self.first_offset = TWIST * (self.d + 1)      # the joints' offsets follow the twists
        # The last parameter, `lag`, is the samples' lag (s) where their pose velocity is
        # known: a nuisance the twists must not take for a deformation (never baked).
        self.lag = self.first_offset + self.n_joints
        self.size = self.lag + 1
        self.max_lag = float(max_lag)
        # rad for rotations and offsets, m for translations: prior_std for all.
        self.prior = np.full(self.size, float(prior_std) ** 2)
        self.prior[self.lag] = self.max_lag ** 2

    def _place_chain(self, place: int, chains: Sequence[int]) -> Optional[int]:
        """Return the learning chain a twist at `place` is baked into (None: no neighbour)."""
        if place - 1 in chains:
            return place - 1                 # N_{place-1} @ X
        if place in chains:
            return place                     # X @ N_place
        return None

    def parameters(self, chains: Sequence[int]) -> np.ndarray:
        """Return the indices of the parameters the learning chains can take."""
        index: List[int] = []
        for place in range(self.d + 1):
            if self._place_chain(place, chains) is not None:
                index.extend(range(TWIST * place, TWIST * (place + 1)))
        for j in sorted(chains):
            s = self.slices[j]
            index.extend(self.first_offset + i for i in range(s.start, s.stop))
        return np.array(index, dtype=int)

    def jacobian(self, decomp: Decomposition, q: np.ndarray, outputs: List[np.ndarray],
                 index: np.ndarray) -> np.ndarray:
        """
        Return J (M, 12, len(index)): the composed pose's change per unit of each parameter.

        At M configurations q (M, n) with the chain outputs there, each (M, 4, 4): one
        sample's step, or a refit's batch (OnlineLearner._refit_layer).
        """
        eye = np.broadcast_to(np.eye(4), (len(q), 4, 4))
        columns = []
        joints = index[index >= self.first_offset] - self.first_offset
        for place in sorted({int(i) // TWIST for i in index if i < self.first_offset}):
            pre = compose(outputs[:place]) if place else eye
            post = compose(outputs[place:]) if place < self.d else eye
            columns.append(flatten_poses(pre[:, None] @ _G @ post[:, None]))
        if len(joints):
            columns.append(flatten_poses(decomp.jacobian(q)[:, joints]))
        return np.concatenate(columns, axis=1).transpose(0, 2, 1)

    def spectrum(self, decomp: Decomposition, chains: Sequence[int],
                 q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return the singular values of `chains`' numbers' Jacobian, as shares of the largest.

        And the directions they belong to (rows, orthonormal, (len(index), len(index))): of
        the Jacobian stacked at the configurations q (M, n).
        """
        index = self.parameters(chains)
        J = self.jacobian(decomp, q, decomp.chain_outputs(q), index).reshape(-1, len(index))
        _, values, directions = np.linalg.svd(J, full_matrices=False)
        return values / values[0], directions

    def free_directions(self, decomp: Decomposition, chains: Sequence[int],
                        q: np.ndarray) -> np.ndarray:
        """
        Return a basis of the changes of `chains`' numbers that change what a robot can.

        Orthonormal, (len(index), r), from the model's Jacobian at the configurations q
        (M, n; gauge_configurations).

        Some of the numbers do what others do: joint 1's offset and a base rotation about
        its axis, the last joint's and a tool rotation about its axis, a joint at a chain's
        end and a rotation about it at that place.  Of a robot's kinematics such a
        combination changes nothing; of a PSOM's interpolation it changes only the
        interpolation error, so the samples along a segment steer it by that error alone,
        and degrees of it moved the map by mm where the arm had not been (docs/LEARNERS.md,
        phase 17).  Of a trig chain, whose basis holds a revolute chain exactly, they change
        nothing at all, and are kept (the identity is returned): whatever their values the
        predictions are the same, and leaving them out too changed the steps at second
        order.
        """
        share, directions = self.spectrum(decomp, chains, q)
        repeated = (share <= GAUGE_TOLERANCE) & (share > ROUNDING)
        if not repeated.any():
            return np.eye(len(share))
        return directions[~repeated].T

    def bakes(self, dx: np.ndarray, index: np.ndarray, chains: Sequence[int]) -> List[Bake]:
        """Return the bakes of an increment dx (len(index),) of the parameters `index`."""
        offsets = np.zeros(self.n_joints)
        for value, i in zip(dx, index):
            if i >= self.first_offset:
                offsets[i - self.first_offset] = value
        sides = {j: {} for j in chains}
        for place in range(self.d + 1):
            j = self._place_chain(place, chains)
            if j is not None:
                k = int(np.searchsorted(index, TWIST * place))
                sides[j]['right' if j == place - 1 else 'left'] = exp_twist(dx[k:k + TWIST])
        return [Bake(j, offset=offsets[self.slices[j]], **sides[j]) for j in sorted(chains)]
