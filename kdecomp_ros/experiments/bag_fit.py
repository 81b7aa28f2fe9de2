"""
`kdecomp fit --bag`: calibrate from a recorded bag of normal operation.

Pairs come from the bag as the learner pairs them live (calibration/bag_pairs.py); the
model is fitted on the training time blocks and scored on the held-out ones, with the keys
of `fit_experiment`.

* trig: from scratch from whatever the robot did (core/trig_from_motion.py).
* dh: the nominal description (a DH robot YAML) calibrated on the training pairs; `save`
  writes the calibrated DH YAML.
* psom: trained again on the grid observations of the offline phase recorded in the bag
  (experiments/bag_psom.py), or refused when the bag has none; scored on the held-out pairs
  outside that phase (at its nodes the model is exact by construction).

Time offset: given (s), or estimated as the learner does (calibration/time_offset.py) with
the model fitted at offset 0, and the pairs then rebuilt at the estimate and refitted.
"""

import json
import time
from typing import Optional, Sequence

import yaml

from .bag_psom import fit_psom_from_phase
from .fit_adapt import _user_decomposition, evaluate, write_model
from ..calibration.bag_pairs import holdout_split, pair_streams, read_streams
from ..calibration.bag_test_set import BagError
from ..calibration.settling import SettleConfig
from ..calibration.time_offset import fit_offset
from ..core.robot import Robot
from ..core.trig_from_motion import fit_trig_from_motion
from ..errors import user_file_error, UserInputError

__all__ = ['BAG_LEARNERS', 'estimate_offset', 'fit_bag']

BAG_LEARNERS = ('trig', 'psom', 'dh')
# Largest time offset the estimate may find (s), as the learner node's estimator.
_MAX_OFFSET = 0.25
# Rounds of (estimate the lag, refit), and the change (s) below which the lag has settled.
# Each round closes only part of the gap (the model was fitted at the previous lag), so
# a settled change must be far below what the poses resolve: stopping at 0.2 ms left the
# demo's 8 ms tracker at 7.81 ms, 0.1 mm at 0.5 m/s (trig 0.083 mm on a uniform test set;
# 7.998 ms and 0.015 mm after 10 rounds to 10 us).
_OFFSET_ROUNDS = 10
_OFFSET_SETTLED = 1e-5
# Fewest training pairs per joint for trig: the fit has a chain per joint, 36 unknowns,
# and each pair gives 12 numbers; 3 pairs per joint would determine it exactly, leaving
# nothing to average the noise over.
_PAIRS_PER_JOINT = 10


def _fit(learner: str, robot: Robot, q, T, grid, chains, split, ridge):
    """Return (model, sizes, grid per chain, passes) fitted to the training pairs."""
    if learner == 'dh':
        from .dh_calibration import calibrate_dh
        return calibrate_dh(robot, q, T), [robot.n], [], 0
    sizes, model = _user_decomposition('trig', robot, grid or '3', chains, split, None,
                                       ridge=ridge)
    if len(q) < _PAIRS_PER_JOINT * robot.n:
        raise UserInputError(f'the bag gives {len(q)} training pairs; trig needs at least '
                             f'{_PAIRS_PER_JOINT * robot.n} ({_PAIRS_PER_JOINT} per joint)')
    try:
        passes, _ = fit_trig_from_motion(model, q, T)
    except ValueError as exc:
        raise UserInputError(f'the recorded motion does not determine the model: {exc}') \
            from None
    return model, sizes, [list(c.grid) for c in model.chains], passes


def estimate_offset(streams, model) -> Optional[float]:
    """Return the tracker's lag (s) that best explains the poses by `model`, or None."""
    origin = min(streams.joint_stamps[0], streams.pose_stamps[0])
    estimate = fit_offset((streams.pose_stamps - origin) * 1e-9, streams.T[:, :3, 3],
                          (streams.joint_stamps - origin) * 1e-9, streams.q,
                          lambda q: model.predict(q)[:, :3, 3], 0.0, _MAX_OFFSET)
    return None if estimate is None else estimate.offset


def fit_bag(bag, robot: Robot, learner: str = 'trig', holdout: float = 0.2,
            pose_time_offset: Optional[float] = None, grid=None, chains: int = 2,
            split: Optional[Sequence[int]] = None, ridge: Optional[float] = None,
            save=None, spacing: str = 'chebyshev',
            settle: Optional[SettleConfig] = None, start: Optional[float] = None,
            end: Optional[float] = None, max_joint_speed: Optional[float] = None) -> dict:
    """
    Fit `learner` to the bag's pairs, score it on the held-out time blocks.

    Only the messages from `start` to `end` s after the bag's start are used (None: all),
    paired with the learner's `max_joint_speed` (rad/s, default its default).  psom trains
    on the bag's offline phase instead (`settle`: when its targets counted as reached;
    default the learner node's settings), with the given offset or 0.
    """
    streams = read_streams(bag, robot.joint_names)
    if start is not None or end is not None:
        try:
            streams = streams.between(start, end)
        except BagError as exc:
            raise BagError(f'{bag}: {exc}') from None
    offset = 0.0 if pose_time_offset is None else pose_time_offset
    start = time.perf_counter()
    stamps, q, T = _pairs(streams, offset, max_joint_speed)
    train, held = holdout_split(stamps, holdout)
    if not held.any() or train.sum() < 2:
        raise BagError(f'{bag}: {len(q)} pairs are too few for a held-out split')
    extra = {}
    if learner == 'psom':
        phase = fit_psom_from_phase(streams, robot, grid, chains, split, spacing, settle,
                                    offset)
        model, sizes, passes = phase.model, phase.sizes, 0
        grids = [list(c.grid) for c in model.chains]
        samples = phase.report.samples
        extra['largest_residual_rad'] = phase.largest_residual
    else:
        model, sizes, grids, passes = _fit(learner, robot, q[train], T[train], grid, chains,
                                           split, ridge)
    # The lag estimated with a model fitted at the previous estimate; each round's model
    # is closer to the robot, so the estimate is too (a few rounds until it settles).  The
    # psom model comes from settled windows, which the lag hardly moves: not refitted.
    for _ in range(_OFFSET_ROUNDS if pose_time_offset is None else 0):
        estimate = estimate_offset(streams, model)
        if estimate is None or abs(estimate - offset) < _OFFSET_SETTLED:
            break
        offset = estimate
        stamps, q, T = _pairs(streams, offset, max_joint_speed)
        train, held = holdout_split(stamps, holdout)
        if learner != 'psom':
            model, sizes, grids, passes = _fit(learner, robot, q[train], T[train], grid,
                                               chains, split, ridge)
    fit_seconds = time.perf_counter() - start
    if learner == 'psom':
        first, last = phase.window_ns
        held &= (stamps < first) | (stamps > last)
        if not held.any():
            raise BagError(f'{bag}: no held-out pairs outside the offline phase '
                           f'({len(q)} pairs) to measure the error on')
    else:
        samples = int(train.sum())
    if save is not None:
        _save(save, learner, model)
    result = {
        'robot': robot.name, 'learner': learner, 'chains': len(sizes), 'split': sizes,
        'grid': grids, 'samples': samples, 'test_size': int(held.sum()),
        'pose_time_offset_ms': offset * 1000.0, 'pairs': len(q),
        'skipped': streams.skipped, **extra,
    }
    if learner == 'trig':
        result['als_passes'] = passes
    result.update(evaluate(model, q[held], T[held]))
    result['fit_seconds'] = fit_seconds
    return result


def _pairs(streams, offset: float, max_joint_speed: Optional[float]):
    try:
        return pair_streams(streams, offset, max_joint_speed)
    except BagError as exc:
        raise BagError(f'{exc} (time offset {offset * 1000:.1f} ms)') from None


def _save(path, learner: str, model) -> None:
    if learner != 'dh':
        write_model(path, model)
        return
    try:
        # JSON round trip: the calibrated values are numpy floats, YAML wants plain ones.
        content = json.loads(json.dumps(model.robot.to_dict(), default=float))
        with open(path, 'w') as f:
            yaml.safe_dump(content, f, sort_keys=False)
    except OSError as exc:
        raise user_file_error(path, exc, 'write the calibrated DH YAML') from None
