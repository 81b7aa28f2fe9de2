"""
The configuration of a calibration session, checked as a whole before anything is built.

Field names are the learner node's parameter names (docs/ROS.md), so the node builds it
with `SessionConfig.from_params`; a clash between values raises `ConfigError` naming the
parameters, which the node reports as a parameter it cannot start with.
"""

from dataclasses import dataclass, fields
from typing import Any, Mapping, Optional, Sequence, Tuple

import numpy as np

from .pairing import PairingConfig
from .settling import SettleConfig
from .shedding import LearnRate, PairBuffer, PredictionThrottle
from .timing_gate import TimingGate
from ..core.decomposition import Decomposition
from ..core.factory import make_decomposition
from ..errors import UserInputError

__all__ = ['ConfigError', 'SessionConfig', 'pairing_config']


# s: the settled window's first part not averaged (settling.SettleConfig.latency_guard)
_LATENCY_GUARD = 0.05


class ConfigError(UserInputError):
    """Session settings that do not fit together; the message names the parameters."""


@dataclass(frozen=True)
class SessionConfig:
    """Everything a session is built from; `mode` and `learning_rate` change at run time."""

    joint_names: Tuple[str, ...]
    joint_lower: Tuple[float, ...]
    joint_upper: Tuple[float, ...]
    learner_type: str = 'psom'
    chains: int = 2
    grid: Tuple[int, ...] = (5,)
    node_spacing: str = 'chebyshev'
    reference: Tuple[float, ...] = ()        # empty: the middle of every joint range
    mode: str = 'concurrent'
    learning_rate: Tuple[float, ...] = ()    # empty: core.training.default_rates
    joint_range_margin: float = 0.1
    model_path: str = ''
    pose_time_offset: float = 0.0            # s, tracker stamp minus capture time
    estimate_time_offset: bool = True
    max_tracker_lag: float = 0.025           # s: timing gate until the offset is sure
    max_joint_state_gap: float = 0.2
    pair_timeout: float = 0.5
    max_joint_speed: Tuple[float, ...] = (10.0,)   # one for all joints or one per joint
    max_future_stamp: float = 1.0
    clock_jump_threshold: float = 1.0
    tracker_timeout: float = 1.0
    predicted_pose_rate_hz: float = 0.0      # 0: answer the newest of every batch
    answer_window: float = 0.003             # s: also answer those this close to the newest
    learn_buffer: int = 50                   # pairs waiting to be learned, at most
    max_learn_rate_hz: float = 120.0         # pairs learned per s at most (0: all)
    refits: str = 'sliced'                   # where concurrent refits run (core.online)
    deformation_layer: bool = True           # core.deformation_layer for one learning chain
    tracker_orientation_noise: float = 4.4e-3    # rad per axis (core.online.pose_noise)
    learning: str = 'in_node'                # or process (calibration.session.LEARNING)
    settle_tolerance: float = 1e-4
    settle_time: float = 0.3
    settle_poses: int = 5
    settle_timeout: float = 5.0
    seed: int = 0                            # random configurations of an offline recipe
    ik_restarts: int = 8
    ik_orientation_weight: float = 0.5
    ik_tolerance: float = 1e-4

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> 'SessionConfig':
        """Build from (converted) node parameters; lists become tuples, extras are ignored."""
        values = {}
        for f in fields(cls):
            if f.name in params:
                value = params[f.name]
                values[f.name] = tuple(value) if isinstance(value, list) else value
        return cls(**values)

    def new_decomposition(self) -> Decomposition:
        """Build an untrained decomposition; ConfigError if the values clash."""
        n = len(self.joint_names)
        for key in ('joint_lower', 'joint_upper'):
            if len(getattr(self, key)) != n:
                raise ConfigError(f'parameter {key}: needs {n} values (one per joint), '
                                  f'got {len(getattr(self, key))}')
        lower, upper = np.array(self.joint_lower), np.array(self.joint_upper)
        if np.any(lower >= upper):
            raise ConfigError('parameters joint_lower/joint_upper: every lower limit must '
                              'be below its upper limit')
        reference = np.array(self.reference) if self.reference else None
        if reference is not None and (len(reference) != n or np.any(reference < lower)
                                      or np.any(reference > upper)):
            raise ConfigError(f'parameter reference: needs {n} values inside the joint '
                              'ranges')
        try:
            return make_decomposition(self.learner_type, list(self.joint_names), lower, upper,
                                      list(self.grid), chains=self.chains,
                                      spacing=self.node_spacing, reference=reference)
        except ValueError as exc:
            raise ConfigError(f'parameters chains/grid: {exc}') from None

    def pairing(self) -> PairingConfig:
        """Return the pairing's parameters; ConfigError naming the one it cannot work with."""
        return pairing_config(self, len(self.joint_names))

    def settling(self) -> SettleConfig:
        """Return when an offline-phase target counts as reached; ConfigError if invalid."""
        try:
            return SettleConfig(self.settle_tolerance, self.settle_time, self.settle_poses,
                                latency_guard=min(_LATENCY_GUARD, self.settle_time / 2))
        except ValueError as exc:
            raise ConfigError(f'parameter {exc}') from None

    def timing_gate(self) -> TimingGate:
        """Return the gate of moving pairs while the time offset is unsure; ConfigError if bad."""
        try:
            return TimingGate(self.max_tracker_lag)
        except ValueError as exc:
            raise ConfigError(f'parameter {exc}') from None

    def shedding(self) -> Tuple[PredictionThrottle, LearnRate, PairBuffer]:
        """Return the load shedding of a session's samples; ConfigError if invalid."""
        try:
            return (PredictionThrottle(self.predicted_pose_rate_hz, self.answer_window),
                    LearnRate(self.max_learn_rate_hz), PairBuffer(self.learn_buffer))
        except ValueError as exc:
            raise ConfigError(f'parameter {exc}') from None

    def rates(self) -> Optional[Sequence[float]]:
        """Return the online rates per chain, or None for the core defaults."""
        return list(self.learning_rate) or None


def pairing_config(params: Any, n_joints: int) -> PairingConfig:
    """
    Return the TimePairing parameters of a node's (learner, evaluator) stream parameters.

    `params` has the attributes or keys pose_time_offset, max_joint_state_gap, pair_timeout,
    max_joint_speed, max_future_stamp and clock_jump_threshold; ConfigError names the one
    the pairing cannot work with.
    """
    def get(name: str):
        return params[name] if isinstance(params, Mapping) else getattr(params, name)

    speed = tuple(get('max_joint_speed'))
    if len(speed) not in (1, n_joints):
        raise ConfigError(f'parameter max_joint_speed: needs 1 or {n_joints} values, got '
                          f'{len(speed)}')
    try:
        return PairingConfig(time_offset=get('pose_time_offset'),
                             max_joint_state_gap=get('max_joint_state_gap'),
                             pair_timeout=get('pair_timeout'),
                             max_future=get('max_future_stamp'),
                             jump=get('clock_jump_threshold'),
                             max_joint_speed=speed[0] if len(speed) == 1 else speed)
    except ValueError as exc:
        raise ConfigError(f'parameter {exc}') from None
