"""
`kdecomp fit --bag --learner psom`: the offline phase recorded in a bag, trained again.

PSOM is bound to its grid: it learns from the poses at the grid nodes of Algorithms 1-2,
which normal motion never gives.  A bag recorded while the learner ran its offline phase
has them as settled windows (calibration/bag_grid.py); the offline recipe is run again
on those observations (`recipes.train_offline` with a `RecordedPhaseArm`), so the model is
the one the learner trained live, with the same configurations.

The grid is `--grid` or found in the bag: the largest uniform grid (per joint, 2 to
_LARGEST_GRID nodes, the user's spacing) whose configurations a few probes find settled,
all of them then required.  The settled joints miss their nodes by the controller's
residual; the model is trained once on the poses as measured, then again with each pose
moved to its node with that model's derivative (settling.correct_to_node, as the learner
does live when it has a model).
"""

from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from .fit_adapt import _user_decomposition
from ..calibration.bag_grid import MissingObservations, RecordedPhaseArm
from ..calibration.bag_pairs import RecordedStreams
from ..calibration.config import SessionConfig
from ..calibration.settling import SettleConfig
from ..core.recipes import recipe_rng, RecordingArm, train_offline
from ..core.robot import Robot

__all__ = ['PhaseFit', 'fit_psom_from_phase', 'learner_settling']

_LARGEST_GRID = 8
# Configurations probed before a candidate grid's whole phase is looked up.
_PROBES = 6


class _BlankArm:
    """An arm that observes the identity: to list the configurations a recipe visits."""

    def observe(self, q: np.ndarray) -> np.ndarray:
        return np.tile(np.eye(4), (len(np.atleast_2d(q)), 1, 1))


class PhaseFit:
    """A PSOM decomposition trained on a recorded offline phase, and how."""

    def __init__(self, model, sizes, report, arm: RecordedPhaseArm, first_residual: float):
        self.model = model
        self.sizes = sizes
        self.report = report
        self.window_ns = arm.window_ns
        self.largest_residual = first_residual


def _phase_configurations(robot: Robot, grid, chains, split, spacing) -> np.ndarray:
    """Return every configuration the psom recipe observes, in its visiting order."""
    _, blank = _user_decomposition('psom', robot, grid, chains, split, spacing)
    recorder = RecordingArm(_BlankArm())
    train_offline(blank, recorder, recipe_rng(0))
    return recorder.observations()[0]


def _found_grid(arm: RecordedPhaseArm, robot: Robot, chains, split, spacing) -> str:
    """Return the largest uniform grid whose probed configurations the bag has settled."""
    settle = arm.settle
    for nodes in range(_LARGEST_GRID, 1, -1):
        needed = _phase_configurations(robot, str(nodes), chains, split, spacing)
        probes = needed[np.linspace(0, len(needed) - 1, _PROBES).round().astype(int)]
        if all(found is not None for found in arm.find(probes)):
            return str(nodes)
    raise MissingObservations(
        f'no recorded offline phase found: no grid of 2 to {_LARGEST_GRID} nodes per joint '
        f'({spacing} spacing) has its configurations settled in the bag (within '
        f'{settle.tolerance:g} rad for {settle.settle_time:g} s); give --grid (and '
        '--spacing, --settle-tolerance) as the learner ran it, or use --learner trig')


def learner_settling(tolerance: Optional[float] = None) -> SettleConfig:
    """Return the learner node's default settling, with another tolerance (rad) if given."""
    config = SessionConfig(('joint',), (0.0,), (1.0,))
    if tolerance is not None:
        config = replace(config, settle_tolerance=tolerance)
    return config.settling()


def fit_psom_from_phase(streams: RecordedStreams, robot: Robot, grid, chains: int,
                        split: Optional[Sequence[int]], spacing: str,
                        settle: Optional[SettleConfig], time_offset: float) -> PhaseFit:
    """
    Train psom on the bag's offline phase; MissingObservations says what is not there.

    `settle` says when the learner took a target as reached (default: its defaults).
    """
    settle = settle or learner_settling()
    offset_ns = int(round(time_offset * 1e9))
    arm = RecordedPhaseArm(streams, settle, offset_ns)
    if grid is None:
        grid = _found_grid(arm, robot, chains, split, spacing)
    arm.require(_phase_configurations(robot, grid, chains, split, spacing))
    sizes, first = _user_decomposition('psom', robot, grid, chains, split, spacing)
    report = train_offline(first, arm, recipe_rng(0))
    residual = arm.largest_residual
    if residual == 0.0:
        return PhaseFit(first, sizes, report, arm, 0.0)
    # The same observations again, each moved to its node with the first model.
    arm.derivative = lambda q: first.jacobian(q[None])[0]
    _, model = _user_decomposition('psom', robot, grid, chains, split, spacing)
    report = train_offline(model, arm, recipe_rng(0))
    return PhaseFit(model, sizes, report, arm, residual)
