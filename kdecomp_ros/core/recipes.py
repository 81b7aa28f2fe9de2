"""
One offline training recipe per learner type.

`train_offline` is what `kdecomp fit` and `kdecomp adapt`, reproduce and the benchmarks run,
and what the learner node's offline phase is to run (through the calibration session, with
`recipe_rng` of its `seed` parameter), so a learner trains the same way everywhere.

* psom, gmm: Algorithms 1-2 (`training.fit_offline`), every chain swept at the reference.
* trig: the chains after the first are swept with their leading joints at random
  configurations (the Algorithm-2 variant of fit_offline, targets through the chains fitted
  so far), then all chains are refitted together to every observed pose (`refine_jointly`):
  the poses of those sweeps carry N1's rotation through the precise positions (trig.py).
  The L form of the decomposition has no such variant: its sweeps stay at the reference and
  only the joint refinement is added.  An arm that measures its settled joints (the
  learner's CommandedArm) gives the refinement the raw poses at those joints.

The random configurations come from the caller's generator (uniform inside the joint ranges,
paired at random with the grid inputs of the sweep: an unstructured design), and every sweep
of the trig recipe is visited in greedy nearest-neighbour order (`ShortMovesArm`), so a real
arm moves a short way between its poses.  Same generator state -> the same model.
"""

from typing import List, Optional, Tuple

import numpy as np

from .arm import Arm, MeasuringArm
from .decomposition import Decomposition
from .training import fit_offline, OfflineReport
from .trig import refine_jointly

__all__ = ['RecordingArm', 'ShortMovesArm', 'nearest_neighbour_order', 'recipe_rng',
           'train_offline']

# The experiments draw their test set from `seed` and the pose noise from `seed + 1`; the
# recipe's own stream is offset so that its configurations are independent of both.
_RECIPE_STREAM = 2


def recipe_rng(seed: int) -> np.random.Generator:
    """Return the recipe's generator for a user seed (the same for the CLI and the node)."""
    return np.random.default_rng(seed + _RECIPE_STREAM)


class RecordingArm:
    """
    An `Arm` that passes observations through and keeps every (q, pose) it saw.

    With `measured_by` (the MeasuringArm at the bottom of `arm`) it keeps the raw poses at
    the measured joints instead of those attributed to the commanded configurations.
    """

    def __init__(self, arm: Arm, measured_by: Optional[MeasuringArm] = None):
        self.arm = arm
        self.measured_by = measured_by
        self._q: List[np.ndarray] = []
        self._T: List[np.ndarray] = []

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Observe through the wrapped arm and record the configurations and poses."""
        T = self.arm.observe(q)
        if self.measured_by is not None:
            measured, raw = self.measured_by.take_measured()
            if len(raw):
                self._q.append(measured)
                self._T.append(raw)
        else:
            self._q.append(np.atleast_2d(q))
            self._T.append(T)
        return T

    def observations(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return every configuration (M, n) and pose (M, 4, 4) observed so far."""
        return np.concatenate(self._q), np.concatenate(self._T)


def nearest_neighbour_order(points: np.ndarray, start: np.ndarray) -> np.ndarray:
    """
    Return the indices of `points` (M, k) in greedy nearest-neighbour order from `start`.

    Each step goes to the closest point not yet visited (Euclidean in joint space): not the
    shortest tour, but a path without the range-wide jumps of a random order.
    """
    remaining = np.ones(len(points), dtype=bool)
    order = np.empty(len(points), dtype=int)
    here = np.asarray(start, dtype=float)
    for i in range(len(points)):
        distance = np.sum((points - here) ** 2, axis=1)
        distance[~remaining] = np.inf
        order[i] = int(np.argmin(distance))
        remaining[order[i]] = False
        here = points[order[i]]
    return order


class ShortMovesArm:
    """
    An `Arm` that visits each batch in greedy nearest-neighbour order, for short moves.

    The poses are returned in the order of the configurations asked for, so a recipe whose
    fits do not depend on the sample order (least squares) learns the same model from the
    same configurations.  The path starts where the previous batch ended (at first: `start`,
    where the arm is assumed to be).
    """

    def __init__(self, arm: Arm, start: np.ndarray):
        self.arm = arm
        self.position = np.asarray(start, dtype=float)

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Observe q (N, n) along a short path; return the poses (N, 4, 4) in q's order."""
        q = np.atleast_2d(q)
        order = nearest_neighbour_order(q, self.position)
        T = np.empty((len(q), 4, 4))
        T[order] = self.arm.observe(q[order])
        self.position = q[order[-1]]
        return T


def _uniform_configurations(decomp: Decomposition, rng: np.random.Generator):
    """Return fit_offline's rest_sampler: uniform random configurations in the joint ranges."""
    def sample(count: int) -> np.ndarray:
        return rng.uniform(decomp.lower, decomp.upper, size=(count, decomp.n_joints))
    return sample


def _train_trig(decomp: Decomposition, arm: Arm, rng: np.random.Generator) -> OfflineReport:
    # The joint refinement takes any configuration: a real arm's poses at its measured joints.
    recorder = RecordingArm(ShortMovesArm(arm, decomp.reference),
                            arm if isinstance(arm, MeasuringArm) else None)
    rest = _uniform_configurations(decomp, rng) if decomp.variant == 'K' else None
    report = fit_offline(decomp, recorder, rest_sampler=rest)
    refine_jointly(decomp, *recorder.observations())
    return report


_RECIPES = {'psom': lambda decomp, arm, rng: fit_offline(decomp, arm),
            'gmm': lambda decomp, arm, rng: fit_offline(decomp, arm),
            'trig': _train_trig}


def train_offline(decomp: Decomposition, arm: Arm, rng: np.random.Generator) -> OfflineReport:
    """
    Train an untrained decomposition offline by its learner type's recipe.

    `arm` is moved and observed (a SimulatedArm, or the node's arm over ROS); `rng` supplies
    any random configurations the recipe visits (see `recipe_rng`).  Returns the honest
    count of observed poses.
    """
    try:
        recipe = _RECIPES[decomp.kind]
    except KeyError:
        raise ValueError(f'no offline recipe for learner type {decomp.kind!r}') from None
    return recipe(decomp, arm, rng)
