"""
The experiments behind `kdecomp fit` and `kdecomp adapt`, as plain functions.

They return JSON-ready dicts (the keys of docs/DESIGN.md) so the CLI, the reproduction
scripts and the benchmarks all print the same numbers.  Every model is trained by its learner
type's recipe (core.recipes.train_offline), the one the learner node runs too.
"""

import time
from typing import Callable, List, NamedTuple, Optional, Sequence

import numpy as np

from .motion import Motion, motion_stream
from ..core.arm import add_pose_noise, SimulatedArm
from ..core.decomposition import split_chains
from ..core.factory import make_decomposition
from ..core.metrics import summarize
from ..core.model_io import save_model
from ..core.online import OnlineLearner
from ..core.recipes import recipe_rng, RecordingArm, train_offline
from ..core.robot import Robot
from ..core.training import fit_offline
from ..errors import user_file_error, UserInputError

__all__ = ['adapt_experiment', 'evaluate', 'evaluation_set', 'fit_experiment', 'online_setting',
           'OnlineSetting', 'parse_deformation', 'write_model']


def parse_deformation(text: str) -> Callable[[Robot], Robot]:
    """
    Parse 'tool:X_M' (extend the last link by X m), 'encoder:DEG' (shift every encoder).

    'link:X_M' lengthens every link (DH a) by X m: a deformation inside the chains, which no
    rigid transform at a chain end or joint offset (core.deformation_layer) holds.  'none'
    leaves the robot intact (do-no-harm runs of online learning).
    """
    if text == 'none':
        return lambda robot: robot
    usage = f'deformation must be tool:X_M, encoder:DEG, link:X_M or none, got {text!r}'
    kind, _, value = text.partition(':')
    try:
        amount = float(value)
    except ValueError:
        raise UserInputError(usage) from None
    if not np.isfinite(amount):
        raise UserInputError(f'deformation amount must be finite, got {text!r}')
    if kind == 'tool':
        return lambda robot: robot.with_tool([amount, 0.0, 0.0])
    if kind == 'encoder':
        return lambda robot: robot.with_encoder_offset(np.radians(amount))
    if kind == 'link':
        return lambda robot: robot.with_link_change(amount)
    raise UserInputError(usage)


def evaluate(model, q_test: np.ndarray, T_test: np.ndarray) -> dict:
    """Error summary of a model on a test set (mm and degrees)."""
    return summarize(model.predict(q_test), T_test)


def evaluation_set(robot: Robot, truth: Robot, test_size: int, seed: int):
    """
    Return the experiments' test set: `test_size` configurations of `robot`, poses of `truth`.

    Drawn from `seed` alone, so any model of the robot (from `kdecomp fit`, or the learner
    node's offline phase) can be scored on the very set `kdecomp fit --seed` reports.
    """
    q_test = robot.random_configurations(test_size, np.random.default_rng(seed))
    return q_test, truth.fk(q_test)


def _user_decomposition(learner: str, robot: Robot, grid, chains: int,
                        split: Optional[Sequence[int]], spacing: Optional[str], **options):
    """
    Return the chain lengths and the untrained decomposition the user's settings describe.

    The settings come from the command line (or a script), so one the core rejects (a grid
    too small for trig, more chains than joints, ...) is a UserInputError.
    """
    try:
        sizes = list(split) if split is not None else split_chains(robot.n, chains)
        return sizes, make_decomposition(learner, robot.joint_names, robot.lower, robot.upper,
                                         grid, split=sizes, spacing=spacing, **options)
    except ValueError as exc:
        raise UserInputError(str(exc)) from None


def fit_experiment(robot: Robot, learner: str = 'psom', grid='5', chains: int = 2,
                   split: Optional[Sequence[int]] = None, spacing: Optional[str] = None,
                   components: Optional[int] = None, noise_position_mm: float = 0.0,
                   noise_orientation_deg: float = 0.0, test_size: int = 1000,
                   seed: int = 0, truth=None, ridge: Optional[float] = None,
                   save=None) -> dict:
    """
    Learn `robot` offline (Algorithms 1-2), then measure the test-set error.

    With `truth` (a Robot or `DeformedRobot` with the same joints) the poses are observed
    on the truth and the test set is the truth's; the model-free learners use `robot` only
    for joint names and ranges, while `learner='dh'` calibrates `robot` (the nominal DH
    model) on the very configurations the decomposition's offline phase would visit
    (the chain sweeps of Algorithms 1-2 for this grid and split).  `ridge` goes to trig.
    With `save` (a path) the trained model is written there, a file the learner node loads
    with `model_path` (a DH calibration is not a learner model: refused).
    """
    truth = robot if truth is None else truth
    if truth.n != robot.n:
        raise UserInputError(f'truth has {truth.n} joints, the robot {robot.n}')
    q_test, T_test = evaluation_set(robot, truth, test_size, seed)
    options = {}
    if learner == 'gmm':
        options = {'components': components, 'seed': seed}
    if learner == 'trig':
        options = {'ridge': ridge}
    arm = SimulatedArm(truth, noise_position_mm / 1000.0, np.radians(noise_orientation_deg),
                       np.random.default_rng(seed + 1))
    if learner == 'dh':
        if save is not None:
            raise UserInputError('--save: a dh calibration is not a learner model (use a '
                                 'psom, gmm or trig learner)')
        return _fit_dh(robot, arm, grid, chains, split, spacing, q_test, T_test, test_size)
    sizes, model = _user_decomposition(learner, robot, grid, chains, split, spacing, **options)
    start = time.perf_counter()
    report = train_offline(model, arm, recipe_rng(seed))
    fit_seconds = time.perf_counter() - start
    if save is not None:
        write_model(save, model)
    result = {
        'robot': robot.name, 'learner': learner, 'chains': len(sizes), 'split': sizes,
        'grid': [list(c.grid) for c in model.chains], 'samples': report.samples,
        'samples_per_chain': report.samples_per_chain,
        'reference_samples': report.reference_samples, 'test_size': test_size,
    }
    result.update(evaluate(model, q_test, T_test))
    result['fit_seconds'] = fit_seconds
    return result


def write_model(path, model) -> None:
    """Save a trained model where the user asked; an OSError becomes a UserFileError."""
    try:
        save_model(path, model)
    except OSError as exc:
        raise user_file_error(path, exc, 'write the model') from None


def _fit_dh(nominal: Robot, arm, grid, chains, split, spacing, q_test, T_test,
            test_size) -> dict:
    """Calibrate the DH model `nominal` on the configurations of the offline sweeps."""
    # Imported here: the calibration pulls in scipy.optimize, which the other paths do not need.
    from .dh_calibration import calibrate_dh
    sizes, layout = _user_decomposition('psom', nominal, grid, chains, split, spacing)
    recorder = RecordingArm(arm)
    report = fit_offline(layout, recorder)
    q, T = recorder.observations()
    start = time.perf_counter()
    calibration = calibrate_dh(nominal, q, T)
    fit_seconds = time.perf_counter() - start
    result = {
        'robot': nominal.name, 'learner': 'dh', 'chains': len(sizes), 'split': sizes,
        'grid': [list(c.grid) for c in layout.chains], 'samples': report.samples,
        'samples_per_chain': report.samples_per_chain,
        'reference_samples': report.reference_samples, 'test_size': test_size,
    }
    result.update(evaluate(calibration, q_test, T_test))
    result['fit_seconds'] = fit_seconds
    result['dh_success'] = calibration.success
    result['dh_rms_position_mm'] = calibration.rms_position_m * 1000.0
    return result


class OnlineSetting(NamedTuple):
    """What an online experiment learns from: the model after its offline phase and a stream."""

    model: object               # the Decomposition, trained on the intact robot
    split: List[int]            # joints per chain
    offline_samples: int
    stream: np.ndarray          # (samples, n) joint states paired with the poses
    poses: np.ndarray           # (samples, 4, 4) noisy poses of the deformed robot
    stamps: Optional[np.ndarray]
    q_test: np.ndarray          # test set of the deformed robot
    T_test: np.ndarray


def online_setting(robot: Robot, deformation: str, samples: int, chains: int = 2,
                   split: Optional[Sequence[int]] = None, grid='5',
                   spacing: Optional[str] = None, test_size: int = 1000, seed: int = 0,
                   learner: str = 'psom', forgetting: Optional[float] = None,
                   motion: Optional[Motion] = None, noise_position_mm: float = 0.0,
                   noise_orientation_deg: float = 0.0) -> OnlineSetting:
    """
    Section V-B's setting: offline model of the intact robot, a stream of the deformed one.

    The stream follows `motion` (default i.i.d. random configurations) and its poses carry
    the given noise; the offline phase stays noise-free.
    """
    motion = Motion() if motion is None else motion
    deformed = parse_deformation(deformation)(robot)
    q_test, T_test = evaluation_set(robot, deformed, test_size, seed)
    options = {'forgetting': forgetting} if learner == 'trig' else {}
    sizes, model = _user_decomposition(learner, robot, grid, chains, split, spacing, **options)
    offline = train_offline(model, SimulatedArm(robot), recipe_rng(seed))
    stream, observed = motion_stream(motion, robot, samples, np.random.default_rng(seed + 1))
    poses = add_pose_noise(deformed.fk(observed), noise_position_mm / 1000.0,
                           np.radians(noise_orientation_deg), np.random.default_rng(seed + 3))
    return OnlineSetting(model, list(sizes), offline.samples, stream, poses,
                         motion.stamps(samples), q_test, T_test)


def adapt_experiment(robot: Robot, deformation: str, mode: str = 'concurrent',
                     samples: int = 1500, chains: int = 2,
                     split: Optional[Sequence[int]] = None, grid='5',
                     spacing: Optional[str] = None, rates: Optional[Sequence[float]] = None,
                     eval_every: Optional[int] = None, test_size: int = 1000,
                     seed: int = 0, learner: str = 'psom',
                     forgetting: Optional[float] = None, motion: Optional[Motion] = None,
                     noise_position_mm: float = 0.0,
                     noise_orientation_deg: float = 0.0,
                     online: Optional[dict] = None) -> dict:
    """
    Section V-B: offline model of the intact robot, deform it, learn online from it.

    The setting is online_setting's.  Learning is the learner node's:
    core.online.OnlineLearner, with `online` its options.  The curve holds
    [samples_seen, mean_mm] on a test set of the deformed robot, from 0.
    """
    motion = Motion() if motion is None else motion
    setting = online_setting(robot, deformation, samples, chains, split, grid, spacing,
                             test_size, seed, learner, forgetting, motion, noise_position_mm,
                             noise_orientation_deg)
    model, q_test, T_test, stamps = setting.model, setting.q_test, setting.T_test, setting.stamps
    eval_every = eval_every or max(1, samples // 50)
    curve = [[0, evaluate(model, q_test, T_test)['mean_mm']]]
    learner_state = OnlineLearner(model, **(online or {}))
    start = time.perf_counter()
    for i, (q, T) in enumerate(zip(setting.stream, setting.poses), start=1):
        learner_state.learn(q, T, mode, rates, stamp=None if stamps is None else stamps[i - 1])
        if i % eval_every == 0 or i == samples:
            curve.append([i, evaluate(model, q_test, T_test)['mean_mm']])
    seconds = time.perf_counter() - start
    result = {
        'robot': robot.name, 'learner': learner, 'chains': len(setting.split),
        'split': setting.split, 'grid': [list(c.grid) for c in model.chains],
        'deformation': deformation, 'mode': mode,
        'offline_samples': setting.offline_samples, 'samples': samples,
        'test_size': test_size, 'motion': motion.to_dict(),
    }
    result.update(evaluate(model, q_test, T_test))
    result['fit_seconds'] = seconds
    for key in ('updates_refused', 'shifts', 'shifts_reverted', 'adaptations_reverted'):
        result[key] = learner_state.counters[key]
    lag = learner_state.residual_lag
    result['residual_lag_ms'] = None if lag is None or stamps is None else lag * 1000.0
    result['curve'] = curve
    return result
