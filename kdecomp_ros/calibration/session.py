"""
The calibration session: one decomposition learned from two streams, ROS-free.

What the learner node does, without rclpy.  A session owns the decomposition (Section III)
and its trained state, the phase (idle -> offline -> online, contract.PHASES) and the mode
rules, the pairing of joint states with end-effector poses by time (pairing.TimePairing:
joints interpolated at each pose's capture time, the time offset estimated online by
time_offset.TimeOffsetEstimator), the stale-tracker watch, online learning of every pair
(core.online.OnlineLearner: Algorithm 3 or its restrictions made safe on trajectories,
`learn_pair`; with `learning` process, in a worker process of its own,
core.learning_process), the offline phase (Algorithms 1-2)
driving a `CommandedArm` from settled windows of both streams, FK queries and IK on the
model, model files with their compatibility checks, and the counters the status reports.
The node converts messages into arrays and stamps, hands them here, and publishes what
comes back.

Every joint state is answered with the model's pose (`predicted_pose`, its stamp); every
pair used online is first predicted with the model as it was before learning from it
(`sample_prediction`, the pose's stamp), which is what the evaluator's online error uses.
"""

from dataclasses import dataclass, replace
from pathlib import Path
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .config import ConfigError, SessionConfig
from .offline_phase import ArmTimeout, CommandedArm
from .pairing import Pair, TimePairing
from .shedding import publication_times
from .stale_tracker import StaleTracker
from .time_offset import TimeOffsetEstimator
from .validation import check_range, InvalidMessage, Rejections
from .. import contract
from ..core.decomposition import compose, Decomposition
from ..core.ik import IKResult, solve_ik
from ..core.learning_process import LearningProcess
from ..core.model_io import load_model, ModelFileError, save_model
from ..core.online import OnlineLearner
from ..core.recipes import recipe_rng, train_offline
from ..core.se3 import identity
from ..core.training import MODES, OfflineReport

__all__ = ['CalibrationSession', 'LEARNING', 'OfflinePhase', 'SessionStatus']

# Where online learning runs: on the caller's thread, between its answers, or in a worker
# process of its own (core.learning_process), the caller predicting with its newest weights.
LEARNING = ('in_node', 'process')

# How often the time offset is re-estimated online (a fit over a 30 s window).
OFFSET_PERIOD_NS = 2 * 10 ** 9
# A new estimate this far from the value in use is logged (smaller refinements: status only).
OFFSET_LOG_STEP_NS = 500_000
# Most pairs learned per batch of messages: bounds the work between two answers to one
# learning step (the rest wait in the bounded buffer, the oldest shed).  At 1 kHz joint
# states + 250 Hz poses a batch completes ~0.25 pairs, so a learner keeping up learns all;
# 4 let up to four steps (~5 ms) hold the next answers back (docs/RATES.md, phase 8).
LEARN_PER_BATCH = 1


@dataclass
class OfflinePhase:
    """A running offline phase: the arm it drives and the decomposition it trains."""

    arm: CommandedArm
    decomp: Decomposition
    previous_phase: str              # restored when the phase fails
    started: float                   # time.monotonic()
    seed: int                        # of the random configurations a recipe visits

    def run(self) -> OfflineReport:
        """Run the offline recipe (blocking, in a worker thread); ArmTimeout if the arm fails."""
        return train_offline(self.decomp, self.arm, recipe_rng(self.seed))


@dataclass
class SessionStatus:
    """What the status reports: trained or not, a one-line message, the value keys."""

    trained: bool
    message: str
    values: Dict[str, object]
    warning: bool = False           # a stream condition the message names


class CalibrationSession:
    """One decomposition, learned offline and online from paired samples."""

    def __init__(self, config: SessionConfig, rejections: Optional[Rejections] = None,
                 info: Callable[[str], None] = lambda text: None,
                 warn: Callable[[str], None] = lambda text: None,
                 sample_prediction: Callable[[int, np.ndarray], None] = lambda stamp, T: None):
        self.config = config
        self.rejections = rejections or Rejections()
        self._info, self._warn = info, warn
        self.decomp = config.new_decomposition()
        self.check_learning(config.mode, config.learning_rate)
        self.trained = False
        self._load_model()
        self.phase = contract.PHASE_ONLINE if self.trained else contract.PHASE_IDLE
        self.offline: Optional[OfflinePhase] = None
        self.pairing = TimePairing(config.pairing())
        self.offset = TimeOffsetEstimator(config.pose_time_offset)
        self.timing_gate = config.timing_gate()
        self._gate_q: Optional[np.ndarray] = None      # the joints of the gate's last pair
        self._offset_checked = 0
        self.stale = StaleTracker(config.tracker_timeout)
        self._sample_prediction = sample_prediction
        self.throttle, self.learn_rate, self.waiting = config.shedding()
        # Built once; reset whenever the model is replaced (an offline phase), so its
        # covariance, residual history and replay memory describe the model it learns.
        self.online = self._new_online()
        self.learned = 0
        self.refused = 0                        # updates the online guards refused
        self.learning_dropped = 0               # pairs the learning process could not take
        self.predictions = 0
        self.stale_poses = 0
        self._batches = self._batches_at_tick = 0     # message batches taken, and at the tick
        self.last_q: Optional[np.ndarray] = None
        self._learned_at_last_status = (0, time.monotonic())

    # -- mode rules ----------------------------------------------------------------------

    def check_learning(self, mode: str, rates) -> None:
        """Raise ConfigError unless the decomposition can learn online in `mode` at `rates`."""
        if mode not in MODES:
            raise ConfigError(f'parameter mode: {mode!r} is not one of {", ".join(MODES)}')
        if mode != 'frozen' and not self._learns_online():
            raise ConfigError(f'parameter mode: learner_type {self.decomp.kind} learns '
                              'offline only; use mode frozen')
        if rates and len(rates) != self.decomp.d:
            raise ConfigError(f'parameter learning_rate: needs {self.decomp.d} values (one '
                              f'per chain) or none, got {len(rates)}')

    def set_learning(self, mode: Optional[str] = None, rates=None) -> None:
        """Change mode and rates together (None: unchanged), or raise ConfigError (no change)."""
        mode = self.config.mode if mode is None else mode
        rates = self.config.learning_rate if rates is None else rates
        self.check_learning(mode, rates)
        self.config = replace(self.config, mode=mode, learning_rate=tuple(rates))

    def _learns_online(self) -> bool:
        return all(c.supports_online for c in self.decomp.chains)

    def _new_online(self):
        """Return the online learner (None for a learner type that learns offline only)."""
        learning = self.config.learning
        if learning not in LEARNING:
            raise ConfigError(f'parameter learning: {learning!r} is not one of '
                              f'{", ".join(LEARNING)}')
        if not self._learns_online():
            return None
        options = {'deformation_layer': self.config.deformation_layer,
                   'noise_orientation_std': self.config.tracker_orientation_noise}
        if learning == 'process':
            return LearningProcess(self.decomp, backlog=self.config.learn_buffer, **options)
        return OnlineLearner(self.decomp, refits=self.config.refits, **options)

    def _sync(self) -> None:
        """Take what the learning process learned since: its newest weights, its counts."""
        if isinstance(self.online, LearningProcess):
            learned, refused, dropped = self.online.update()
            self.learned += learned
            self.refused += refused
            self.learning_dropped += dropped

    def close(self) -> None:
        """Stop the learning process, or the refits' worker process, if there is one."""
        if self.online is not None:
            self.online.close()

    # -- model ---------------------------------------------------------------------------

    def _load_model(self) -> None:
        """Load `model_path` when it exists; any mismatch is fatal, never a silent restart."""
        path = self.config.model_path
        if not path or not Path(path).exists():
            if path:
                self._info(f'no model at {path} yet: starting untrained')
            return
        try:
            decomp = load_model(path)
        except FileNotFoundError:
            raise ModelFileError(f'{path}: vanished while loading') from None
        problems = _mismatches(decomp, self.decomp)
        if problems:
            raise ModelFileError(f'{path}: model does not match the parameters: '
                                 + '; '.join(problems))
        self.decomp = decomp
        self.trained = True
        self._info(f'loaded model {path}')

    def save_model(self) -> Tuple[bool, str]:
        """Write the model to `model_path`; (success, message)."""
        path = self.config.model_path
        if not path:
            return False, 'model_path is empty'
        self._sync()
        try:
            save_model(path, self.decomp)
        except OSError as exc:
            return False, f'cannot write {path}: {exc}'
        return True, f'saved {path}'

    def fk(self, q: np.ndarray) -> np.ndarray:
        """
        Model poses (N, 4, 4) of configurations q (N, n).

        Before any training, a learner that learns offline only has nothing to predict
        from: it answers identities.
        """
        if not self.trained and not self._learns_online():
            return identity(len(q))
        self._sync()
        return self.decomp.predict(q)

    def solve_ik(self, T_goal: np.ndarray) -> Tuple[IKResult, Optional[str]]:
        """
        Solve IK on the model (eq. 12 Jacobian), the first restart from the newest joint state.

        Returns the best solution and, when its residual exceeds ik_tolerance, why it is
        unreachable (else None).
        """
        c = self.config
        self._sync()
        result = solve_ik(self.decomp, T_goal, self.decomp.lower, self.decomp.upper,
                          restarts=c.ik_restarts, q0=self.last_q,
                          orientation_weight=c.ik_orientation_weight,
                          position_tolerance=c.ik_tolerance)
        if result.position_residual_m <= c.ik_tolerance:
            return result, None
        return result, (f'best residual {result.position_residual_m * 1000:.3g} mm, '
                        f'{np.degrees(result.orientation_residual_rad):.3g} deg')

    # -- samples -------------------------------------------------------------------------

    def on_joint_state(self, stamp: int, q: np.ndarray, now: int,
                       publish: Optional[Callable[[np.ndarray], None]]) -> None:
        """Take one joint state (n,): a batch of one (`on_joint_states`)."""
        self.on_joint_states([(stamp, q)], now,
                             None if publish is None else lambda _, T: publish(T))

    def on_joint_states(self, batch: Sequence[Tuple[int, np.ndarray]], now: int,
                        publish: Optional[Callable[[int, np.ndarray], None]],
                        published: Optional[Sequence[Optional[int]]] = None) -> None:
        """
        Take joint states (stamp, q (n,)), oldest first, that arrived together; answer some.

        Every accepted joint state is paired (and observed by a running offline phase);
        those published within answer_window of the newest (`published`: when each was
        published, ns, None where unknown: calibration.shedding.publication_times; without
        it, their stamps) are answered, `publish(stamp, T (1, 4, 4))` each, oldest first
        (with predicted_pose_rate_hz: the newest, unless the rate holds it back): the
        others are counted as skipped predictions (shedding,
        calibration.shedding).  `publish` None: nobody listens, nothing is predicted (nor
        counted as skipped).  A refused joint state (out of range, a stamp rule, an implied
        joint speed above max_joint_speed) is counted and neither predicted, paired nor
        used by the offline phase; the poses it would have bracketed wait for the next
        accepted one.  The pairs completed are then learned.
        """
        self._batches += 1
        kept = [k for k, (stamp, q) in enumerate(batch) if self._accept_joint_state(stamp, q, now)]
        if publish is not None:
            stamps = [batch[k][0] for k in kept]
            times = stamps if published is None else publication_times(
                stamps, [published[k] for k in kept])
            chosen = [batch[kept[k]] for k in self.throttle.take(times, now)]
            if chosen:
                poses = self.fk(np.array([q for _, q in chosen]))
                for (stamp, _), T in zip(chosen, poses):
                    publish(stamp, T[None])
                self.predictions += len(chosen)
        self._learn_waiting()

    def _accept_joint_state(self, stamp: int, q: np.ndarray, now: int) -> bool:
        jumps = self.pairing.jumps
        try:
            check_range(q, self.decomp.lower, self.decomp.upper, self.config.joint_range_margin)
            pairs = self.pairing.add_joint_state(stamp, q, now)
        except InvalidMessage as exc:
            self.rejections(contract.JOINT_STATES, exc)
            return False
        self._after_jump(jumps, contract.JOINT_STATES, stamp)
        self.last_q = q
        self.stale.add_joint_state(now, q)
        if self.offline is not None:
            self.offline.arm.add_joint_state(stamp, q)
        self._queue(pairs)
        return True

    def on_pose(self, stamp: int, T: np.ndarray, now: int) -> None:
        """Take one end-effector pose (4, 4): a batch of one (`on_poses`)."""
        self.on_poses([(stamp, T)], now)

    def on_poses(self, batch: Sequence[Tuple[int, np.ndarray]], now: int) -> None:
        """
        Take end-effector poses (stamp, T (4, 4)), oldest first, that arrived together.

        Each is paired; the pairs completed are then learned.  A stale pose (the tracker
        holding its last frame while the joints move) is counted and not learned (`_queue`).
        """
        self._sync()
        self._batches += 1
        for stamp, T in batch:
            self._accept_pose(stamp, T, now)
        self._learn_waiting()

    def _accept_pose(self, stamp: int, T: np.ndarray, now: int) -> None:
        self.stale.pose_arrived(now)
        jumps = self.pairing.jumps
        try:
            pairs = self.pairing.add_pose(stamp, T, now)
        except InvalidMessage as exc:
            self.rejections(contract.END_EFFECTOR_POSE, exc)
            return
        self._after_jump(jumps, contract.END_EFFECTOR_POSE, stamp)
        if self.offline is not None:
            self.offline.arm.add_pose(stamp, T)
        self._queue(pairs)

    def _after_jump(self, jumps: int, stream: str, stamp: int) -> None:
        if self.pairing.jumps != jumps:
            self.offset.clear()
            self._warn(f'clock jumped back on {stream} (stamp {stamp} ns): new epoch, no '
                       'pair across it')

    def _queue(self, pairs: List[Pair]) -> None:
        """
        Put completed pairs in the learning buffer; a stale pose's pair is counted only.

        The time-offset estimator's window takes them all; the learning buffer those
        max_learn_rate_hz admits (calibration.shedding.LearnRate).
        """
        for pair in pairs:
            if self.stale.is_frozen(pair.T, pair.q):
                self.stale_poses += 1
                continue
            self.offset.add_pair(pair.stamp, pair.joint_stamp, pair.q, pair.T[:3, 3])
            if self.learn_rate.admits(pair.stamp):
                self.waiting.extend([pair])

    def _learn_waiting(self, limit: int = LEARN_PER_BATCH) -> None:
        """
        Learn up to `limit` waiting pairs, oldest first (at most learn_buffer wait).

        A learning process takes them all: sending a pair holds no answer back.
        """
        if isinstance(self.online, LearningProcess):
            limit = self.config.learn_buffer
        for pair in self.waiting.take(limit):
            self.learn_pair(pair.stamp, pair.q, pair.T, pair.velocity)

    def learn_pair(self, stamp: int, q: np.ndarray, T: np.ndarray,
                   velocity: Optional[np.ndarray] = None) -> None:
        """
        Use one pair online: publish its prediction, then one learning step.

        The prediction (the model before the update, the pose's stamp) goes to
        `sample_prediction` for every pair while online, frozen included, so the online
        error is measured on exactly the pairs the learner sees.  This is the one place a
        pair reaches the model (core.online.OnlineLearner); nothing is learned while idle,
        during an offline phase (its observations are settled windows, not pairs) or
        frozen.  An update the learner's guards refuse (an outlier, a non-finite result)
        is counted, not learned.
        """
        if self.offline is not None or self.phase != contract.PHASE_ONLINE:
            return
        outputs = self.decomp.chain_outputs(q[None])
        predicted = compose(outputs)[0]
        self._sample_prediction(stamp, predicted)
        if self.config.mode == 'frozen':
            return
        # With estimate_time_offset the offset in use is a guess until the estimate is sure.
        sure = self.offset.confident or not self.config.estimate_time_offset
        last_q, self._gate_q = self._gate_q, q
        previous = None if sure or last_q is None else self.decomp.predict(last_q[None])[0]
        if not self.timing_gate.admits(stamp, predicted, T, sure, previous):
            return
        # With the joints' velocity the learner undoes the lag the pairing left
        # (core.residual_lag): when the offset is given, not estimated here (one
        # estimator per stream; two chased each other in the demo's concurrent stage).
        # The stamp goes with it: the time since the last pair weighs a moving sample.
        moving = velocity is not None and not self.config.estimate_time_offset
        learned = self.online.learn(
            q, T, self.config.mode, self.config.rates(), [o[0] for o in outputs],
            stamp=stamp / 1e9 if moving else None, velocity=velocity if moving else None)
        # None: sent to the learning process (counted by _sync), or only fed the lag
        # estimate (held_for_lag).
        if learned is None:
            return
        if learned:
            self.learned += 1
        else:
            self.refused += 1

    def tick(self, now: int) -> None:
        """
        Do what no message triggers (call it periodically, e.g. every 0.5 s).

        Drops the poses no joint state bracketed within pair_timeout, learns the pairs still
        waiting, and refines the time offset (estimate_time_offset) against the model every
        OFFSET_PERIOD s once trained: the pairing switches to an estimate only when the
        estimator is confident.  The waiting pairs are learned all at once only when the
        streams stopped (no message since the last tick); while they flow, one, as a batch
        of messages does: a full buffer learned at once would hold the answers for ~50 ms.
        """
        self._sync()
        self.pairing.expire(now)
        quiet = self._batches == self._batches_at_tick
        self._batches_at_tick = self._batches
        self._learn_waiting(self.config.learn_buffer if quiet else LEARN_PER_BATCH)
        if (not self.config.estimate_time_offset or not self.trained
                or self.offline is not None or now - self._offset_checked < OFFSET_PERIOD_NS):
            return
        self._offset_checked = now
        decomp = self.decomp
        before, was_sure = self.pairing.time_offset_ns, self.offset.confident
        if self.offset.update(lambda q: decomp.predict(q)[:, :3, 3]):
            self.pairing.time_offset_ns = int(round(self.offset.offset * 1e9))
            # The learner's own residual lag is relative to the pairing in use.
            self.online.retime((self.pairing.time_offset_ns - before) * 1e-9)
            # Said when it matters; the status always has the value in use.
            if not was_sure or abs(self.pairing.time_offset_ns - before) >= OFFSET_LOG_STEP_NS:
                self._info(f'time offset now {self.offset.offset_ms:.2f} ms (estimated)')

    # -- offline phase -------------------------------------------------------------------

    def begin_offline_phase(self, command: Callable[[np.ndarray], None]
                            ) -> Optional[OfflinePhase]:
        """
        Start an offline phase sending targets through `command`; None if one runs.

        A trained model (an earlier phase, a model file) gives the first-order correction
        of each settled observation to its node; without one the residuals are reported.
        """
        if self.offline is not None:
            return None
        c = self.config
        model = self.decomp if self.trained else None
        derivative = None if model is None else (lambda q: model.jacobian(q[None])[0])
        arm = CommandedArm(command, c.settling(), c.settle_timeout,
                           lambda: self.pairing.time_offset_ns, derivative)
        self.offline = OfflinePhase(arm, c.new_decomposition(), self.phase, time.monotonic(),
                                    c.seed)
        self.phase = contract.PHASE_OFFLINE
        return self.offline

    def end_offline_phase(self, report: Optional[OfflineReport],
                          error: Optional[ArmTimeout] = None) -> Tuple[bool, str]:
        """
        Finish the running phase: install its model (report) or keep the old one (error).

        Returns (success, message).
        """
        phase, self.offline = self.offline, None
        if report is None:
            self.phase = phase.previous_phase
            return False, f'offline phase failed after {phase.arm.samples} observations: {error}'

        self.decomp = phase.decomp
        if self.online is not None:         # None: a learner type that learns offline only
            self.online.reset(self.decomp)
        self.trained = True
        self.offset.clear()             # residuals against the old model say nothing now
        self.phase = contract.PHASE_ONLINE
        message = (f'samples per chain {report.samples_per_chain}, reference samples '
                   f'{report.reference_samples}, total {report.samples}, '
                   f'{time.monotonic() - phase.started:.2f} s, {phase.arm.report()}')
        return True, message

    # -- status --------------------------------------------------------------------------

    def status(self, now: int) -> SessionStatus:
        """Status values (contract keys); the rate is over the time since the last call."""
        self._sync()
        learned, since = self._learned_at_last_status
        wall = time.monotonic()
        rate = (self.learned - learned) / max(wall - since, 1e-9)
        self._learned_at_last_status = (self.learned, wall)
        p = self.pairing
        values = {contract.KEY_MODE: self.config.mode, contract.KEY_PHASE: self.phase,
                  contract.KEY_LEARNER_TYPE: self.decomp.kind,
                  contract.KEY_CHAINS: self.decomp.d,
                  contract.KEY_SAMPLES_LEARNED: self.learned,
                  contract.KEY_PREDICTIONS: self.predictions,
                  contract.KEY_PREDICTIONS_SKIPPED: self.throttle.skipped,
                  contract.KEY_POSES_SKIPPED: self.waiting.skipped + self.learning_dropped,
                  contract.KEY_SAMPLES_REJECTED: self.rejections.total,
                  contract.KEY_UPDATES_REFUSED: self.refused,
                  contract.KEY_RATE_HZ: rate, contract.KEY_CLOCK_JUMPS: p.jumps,
                  contract.KEY_PAIRS: p.pairs,
                  contract.KEY_PAIRS_THINNED: self.learn_rate.thinned,
                  contract.KEY_POSES_DROPPED: sum(p.dropped.values()),
                  contract.KEY_STALE_POSES: self.stale_poses,
                  contract.KEY_TIME_OFFSET_MS: p.time_offset_ns / 1e6,
                  contract.KEY_TIME_OFFSET_ESTIMATED: self.offset.confident,
                  contract.KEY_HELD_FOR_TIME_OFFSET: self.timing_gate.held}
        if self.offset.last is not None:
            values[contract.KEY_TIME_OFFSET_LAST_MS] = self.offset.last.offset * 1e3
        if self.online is not None:
            counters = self.online.counters      # empty until a learning process reports
            values[contract.KEY_SHIFTS] = counters.get('shifts', 0)
            values[contract.KEY_SHIFTS_REVERTED] = counters.get('shifts_reverted', 0)
            values[contract.KEY_UNEXPLAINED_SHIFTS] = counters.get('unexplained_shifts', 0)
            values[contract.KEY_ADAPTATIONS_REVERTED] = counters.get('adaptations_reverted', 0)
            values[contract.KEY_HELD_UNLEARNABLE] = counters.get('held_unlearnable', 0)
            values[contract.KEY_DRIFTS] = counters.get('drifts', 0)
            values[contract.KEY_LAYER_REFITS] = counters.get('layer_refits', 0)
            values[contract.KEY_LAYER_STEPS_REFUSED] = counters.get('layer_steps_refused', 0)
            values[contract.KEY_REFITS] = counters.get('refits', 0)
            values[contract.KEY_REFITS_SKIPPED] = counters.get('refits_skipped', 0)
            values[contract.KEY_RESIDUAL_LAG_MS] = counters.get('residual_lag_ms', 0.0)
            values[contract.KEY_HELD_FOR_LAG] = counters.get('held_for_lag', 0)
        values.update({contract.dropped_key(k): v for k, v in sorted(p.dropped.items())})
        values.update(self.rejections.values())
        warnings = self._conditions(now)
        if not self.trained:
            message = 'untrained: call ~/start_offline_phase or set model_path'
        else:
            message = f'{self.phase}, mode {self.config.mode}'
        if warnings:
            message = '; '.join(warnings + [message])
        return SessionStatus(self.trained, message, values, bool(warnings))

    def _conditions(self, now: int) -> List[str]:
        """Return what is wrong with the streams, each sentence starting with its name."""
        found = []
        skew = self.pairing.clock_mismatch
        if skew is not None:
            found.append(f'{contract.CONDITION_CLOCK_MISMATCH}: the end_effector_pose stamps '
                         f'lie {skew:+.3f} s from the joint_states stamps (tracker clock not '
                         "synchronised with the driver's? set pose_time_offset or sync the "
                         'clocks)')
        strays = self.pairing.second_source
        if strays:
            found.append(f'{contract.CONDITION_SECOND_JOINT_SOURCE}: {strays} joint states '
                         f'within {self.pairing.config.buffer:g} s contradict the stream and '
                         'agree with each other (a second publisher on joint_states, such as '
                         'joint_state_publisher?); they are refused, the denser source is '
                         'learned from')
        condition = self.stale.condition(now)
        if condition is not None:
            found.append(f'{condition.key}: {condition.detail}')
        if self.online is not None and self.online.counters.get('learning_held'):
            found.append(f'{contract.CONDITION_UNLEARNABLE_DEFORMATION}: the model adapted to '
                         f'the last shift in mode {self.config.mode} explained the pairs since '
                         'worse than the model before it (a deformation its learning chains '
                         'cannot take, such as a tool in n1_only?); the model before it is '
                         'kept and nothing is learned until the next shift or a switch of '
                         'mode (concurrent learns every chain)')
        return found


def _mismatches(found: Decomposition, want: Decomposition) -> List[str]:
    """List what makes a loaded model unusable with the configured one (empty: compatible)."""
    problems = []
    if found.kind != want.kind:
        problems.append(f'learner type {found.kind}, not {want.kind}')
    if found.joint_names != want.joint_names:
        problems.append(f'joints {found.joint_names}, not {want.joint_names}')
    elif not (np.allclose(found.lower, want.lower) and np.allclose(found.upper, want.upper)):
        problems.append('other joint ranges')
    if found.d != want.d:
        problems.append(f'{found.d} chains, not {want.d}')
    return problems
