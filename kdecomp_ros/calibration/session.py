"""
The calibration session: one decomposition learned from two streams, ROS-free.

What the learner node does, without rclpy.  A session owns the decomposition (Section III)
and its trained state, the phase (idle -> offline -> online, contract.PHASES) and the mode
rules, the pairing of joint states with end-effector poses, online learning of every pair
(core.online.OnlineLearner: Algorithm 3 or its restrictions made safe on trajectories,
`learn_pair`), the offline phase (Algorithms 1-2) driving
a `CommandedArm`, FK queries and IK on the model, model files with their compatibility
checks, and the counters the status reports.  The node converts messages into arrays and
stamps, hands them here, and publishes what comes back.

Every joint state is predicted with the model as it was before learning from it; the chain
outputs of that prediction are kept and reused when its pair is learned, unless the model
changed in between (`_version`).
"""

from dataclasses import dataclass, replace
from pathlib import Path
import time
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from .config import ConfigError, SessionConfig
from .offline_phase import ArmTimeout, CommandedArm
from .stamp_sync import JointPosePairing, SyncResult
from .validation import check_range, InvalidMessage, Rejections
from .. import contract
from ..core.decomposition import compose, Decomposition
from ..core.ik import IKResult, solve_ik
from ..core.model_io import load_model, ModelFileError, save_model
from ..core.online import OnlineLearner
from ..core.recipes import recipe_rng, train_offline
from ..core.se3 import identity
from ..core.training import MODES, OfflineReport

__all__ = ['CalibrationSession', 'OfflinePhase', 'SessionStatus']

_STREAMS = (contract.JOINT_STATES, contract.END_EFFECTOR_POSE)
_UNPAIRED = ('joint_state_without_pose', 'pose_without_joint_state')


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


class CalibrationSession:
    """One decomposition, learned offline and online from paired samples."""

    def __init__(self, config: SessionConfig, rejections: Optional[Rejections] = None,
                 info: Callable[[str], None] = lambda text: None,
                 warn: Callable[[str], None] = lambda text: None):
        self.config = config
        self.rejections = rejections or Rejections()
        self._info, self._warn = info, warn
        self.decomp = config.new_decomposition()
        self.check_learning(config.mode, config.learning_rate)
        self.trained = False
        self._load_model()
        self.phase = contract.PHASE_ONLINE if self.trained else contract.PHASE_IDLE
        self.offline: Optional[OfflinePhase] = None
        self.pairing = JointPosePairing(
            int(config.sync_tolerance * 1e9), int(config.max_future_stamp * 1e9),
            jump_ns=int(config.clock_jump_threshold * 1e9))
        # Built once; reset whenever the model is replaced (an offline phase), so its
        # covariance, residual history and replay memory describe the model it learns.
        self.online = OnlineLearner(self.decomp) if self._learns_online() else None
        self.learned = 0
        self.refused = 0                        # updates the online guards refused
        self.predictions = 0
        self.last_q: Optional[np.ndarray] = None
        self._version = 0                       # bumped whenever the model changes
        self._prediction: Tuple[Optional[int], int, Optional[List[np.ndarray]]] = (
            None, -1, None)                     # (stamp, model version, chain outputs)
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

    def set_learning(self, mode: str, rates) -> None:
        """Change mode and rates together, or raise ConfigError and change nothing."""
        self.check_learning(mode, rates)
        self.config = replace(self.config, mode=mode, learning_rate=tuple(rates))

    def _learns_online(self) -> bool:
        return all(c.supports_online for c in self.decomp.chains)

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
        return self.decomp.predict(q)

    def solve_ik(self, T_goal: np.ndarray) -> Tuple[IKResult, Optional[str]]:
        """
        Solve IK on the model (eq. 12 Jacobian), the first restart from the newest joint state.

        Returns the best solution and, when its residual exceeds ik_tolerance, why it is
        unreachable (else None).
        """
        c = self.config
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
                       publish: Callable[[np.ndarray], None]) -> None:
        """
        Take a joint state (n,): `publish` its predicted pose (1, 4, 4), then pair it.

        A refused joint state is counted and neither predicted nor paired.
        """
        try:
            check_range(q, self.decomp.lower, self.decomp.upper, self.config.joint_range_margin)
            self.pairing.check_joint_state(stamp, now)
        except InvalidMessage as exc:
            self.rejections(contract.JOINT_STATES, exc)
            return
        self.last_q = q
        publish(self._predict_joint_state(stamp, q))
        self.predictions += 1
        self._paired(0, stamp, lambda: self.pairing.add_joint_state(stamp, q, now))

    def on_pose(self, stamp: int, T: np.ndarray, now: int) -> None:
        """Take an end-effector pose (4, 4) and pair it."""
        self._paired(1, stamp, lambda: self.pairing.add_pose(stamp, T, now))

    def _predict_joint_state(self, stamp: int, q: np.ndarray) -> np.ndarray:
        if not self.trained:
            return self.fk(q[None])
        outputs = self.decomp.chain_outputs(q[None])
        self._prediction = (stamp, self._version, [o[0] for o in outputs])
        return compose(outputs)

    def _paired(self, stream: int, stamp: int, add: Callable[[], SyncResult]) -> None:
        try:
            result = add()
        except InvalidMessage as exc:
            self.rejections(_STREAMS[stream], exc)
            return
        if result.clock_jump:
            self._warn(f'clock jumped back on {_STREAMS[stream]} (stamp {stamp} ns): new '
                       'epoch, no pair across it')
        for dropped_stream, dropped_stamp in result.dropped:
            self.rejections('unpaired message', InvalidMessage(
                _UNPAIRED[dropped_stream], f'stamp {dropped_stamp} ns'))
        if result.pair is not None:
            self.learn_pair(result.pair.stamp, result.pair.first, result.pair.second)

    def learn_pair(self, stamp: int, q: np.ndarray, T: np.ndarray) -> None:
        """
        Use one pair: an observation for a running offline phase, else one online step.

        The one place a pair reaches the model (core.online.OnlineLearner); nothing is
        learned while idle or frozen.  An update the learner's guards refuse (an outlier,
        a non-finite result) is counted, not learned.
        """
        if self.offline is not None:
            self.offline.arm.offer(q, T)
            return
        mode = self.config.mode
        if mode == 'frozen' or self.phase != contract.PHASE_ONLINE:
            return
        cached_stamp, version, outputs = self._prediction
        if cached_stamp != stamp or version != self._version:
            outputs = None
        if self.online.learn(q, T, mode, self.config.rates(), outputs):
            self._version += 1
            self.learned += 1
        else:
            self.refused += 1

    # -- offline phase -------------------------------------------------------------------

    def begin_offline_phase(self, command: Callable[[np.ndarray], None]
                            ) -> Optional[OfflinePhase]:
        """Start an offline phase sending targets through `command`; None if one runs."""
        if self.offline is not None:
            return None
        c = self.config
        self.offline = OfflinePhase(CommandedArm(command, c.settle_tolerance, c.settle_timeout),
                                    c.new_decomposition(), self.phase, time.monotonic(),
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
        self.online.reset(self.decomp)
        self.trained = True
        self._version += 1
        self.phase = contract.PHASE_ONLINE
        message = (f'samples per chain {report.samples_per_chain}, reference samples '
                   f'{report.reference_samples}, total {report.samples}, '
                   f'{time.monotonic() - phase.started:.2f} s')
        return True, message

    # -- status --------------------------------------------------------------------------

    def status(self) -> SessionStatus:
        """Status values (contract keys); the rate is over the time since the last call."""
        learned, since = self._learned_at_last_status
        now = time.monotonic()
        rate = (self.learned - learned) / max(now - since, 1e-9)
        self._learned_at_last_status = (self.learned, now)
        values = {contract.KEY_MODE: self.config.mode, contract.KEY_PHASE: self.phase,
                  contract.KEY_LEARNER_TYPE: self.decomp.kind,
                  contract.KEY_CHAINS: self.decomp.d,
                  contract.KEY_SAMPLES_LEARNED: self.learned,
                  contract.KEY_PREDICTIONS: self.predictions,
                  contract.KEY_SAMPLES_REJECTED: self.rejections.total,
                  contract.KEY_UPDATES_REFUSED: self.refused,
                  contract.KEY_RATE_HZ: rate, contract.KEY_CLOCK_JUMPS: self.pairing.jumps}
        values.update(self.rejections.values())
        if not self.trained:
            message = 'untrained: call ~/start_offline_phase or set model_path'
        else:
            message = f'{self.phase}, mode {self.config.mode}'
        return SessionStatus(self.trained, message, values)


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
