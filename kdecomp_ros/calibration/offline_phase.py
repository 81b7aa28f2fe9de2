"""
The offline phase over streams: command a configuration, wait for a settled observation.

`CommandedArm` is a core `Arm` for a real (or simulated) robot seen only through its
streams.  `observe` sends each target through the command callable it is given (the learner
node publishes it as a joint command or a one-point trajectory) and waits until the joints
have settled at it (settling.SettleDetector: within `settle_tolerance` for `settle_time`,
with at least `settle_poses` tracker poses captured meanwhile); the observation is the
average of those poses.  The calibration session feeds every accepted joint state and pose
to `add_joint_state` / `add_pose`.

The settled joints miss the node by the controller's residual.  The pose is moved to the
node to first order (settling.correct_to_node) with the derivative of a kinematic model
when the session has one (a model trained before, or loaded); without one the residual is
not hidden: `uncorrected` counts the observations attributed to their node as measured and
`largest_residual` says by how much (rad), for the phase's report.  Every raw observation at
its measured joints is also kept (`take_measured`, core.arm.MeasuringArm): trig's joint
refinement learns from those, so for trig nothing is attributed to a node in the end.

A target whose observation does not come (occlusion, a lost command) is commanded once
more; when the retry fails too, `ArmTimeout` names the configuration and the reason, so the
offline phase fails cleanly.  ROS-free: the node supplies the publisher and the thread.
"""

import threading
import time
from typing import Callable, List, Optional, Tuple

import numpy as np

from .settling import correct_to_node, Observation, SettleConfig, SettleDetector

__all__ = ['ArmTimeout', 'CommandedArm', 'Derivative']

# q (n,) -> dT/dq_j (n, 4, 4) of a kinematic model at q
Derivative = Callable[[np.ndarray], np.ndarray]

_ATTEMPTS = 2                  # a target is commanded once and retried once


class ArmTimeout(RuntimeError):
    """The arm sent no usable observation in time; the message says which case."""


class CommandedArm:
    """An `Arm` (core.arm) whose moves are joint commands and observations settled windows."""

    def __init__(self, command: Callable[[np.ndarray], None], settle: SettleConfig,
                 settle_timeout: float, time_offset_ns: Callable[[], int] = lambda: 0,
                 derivative: Optional[Derivative] = None, resend_period: float = 0.5):
        self._command = command
        self.settle = settle
        self.settle_timeout = float(settle_timeout)
        self._time_offset_ns = time_offset_ns
        self.derivative = derivative
        self.resend_period = float(resend_period)
        self._cond = threading.Condition()
        self._detector = SettleDetector(settle)
        self._observation: Optional[Observation] = None
        self._joint_states = 0          # since the current target was set
        self._poses = 0
        self._last_joint = 0.0          # time.monotonic() of the newest joint state
        self.samples = 0
        self.uncorrected = 0
        self.largest_residual = 0.0
        self.target_times = []          # s from command to observation, per target
        self.settle_times = []          # s from the joints reaching it to observation
        self._reached: Optional[float] = None
        self._measured: List[Observation] = []
        self.measured_taken = 0         # observations a recipe took at the measured joints

    def add_joint_state(self, stamp_ns: int, q: np.ndarray) -> None:
        """Take an accepted joint state (the node's joints, stamps increasing)."""
        with self._cond:
            self._joint_states += 1
            self._last_joint = time.monotonic()
            self._detector.add_joint_state(stamp_ns, q)
            if self._reached is None and self._detector.within:
                self._reached = self._last_joint
            self._check()

    def add_pose(self, stamp_ns: int, T: np.ndarray) -> None:
        """Take an accepted, fresh tracker pose (stamps increasing)."""
        with self._cond:
            self._poses += 1
            self._detector.add_pose(stamp_ns, T)
            self._check()

    def _check(self) -> None:
        if self._detector.target is not None and self._observation is None:
            self._observation = self._detector.observation()
            if self._observation is not None:
                self._cond.notify_all()

    def _failure(self, target: np.ndarray) -> str:
        """Say why no observation of `target` came (with the lock held)."""
        if self._joint_states == 0:
            return 'no joint_states arrived'
        if self._poses == 0:
            return 'no end_effector_pose arrived (tracker silent or occluded)'
        silent = time.monotonic() - self._last_joint
        if silent > min(1.0, self.settle_timeout / 2):
            # Not a slow arm: one that vanished (killed, unplugged) mid-move.
            return f'the arm stopped publishing joint_states {silent:.1f} s ago'
        if not self._detector.settled:
            return (f'the joints did not settle within {self.settle.tolerance:g} rad for '
                    f'{self.settle.settle_time:g} s (last reported '
                    f'{np.round(self._detector.last_q, 4).tolist()})')
        return (f'fewer than {self.settle.settle_poses} end_effector_pose frames while '
                'settled (tracker occluded or dropping frames)')

    def _attempt(self, target: np.ndarray) -> Optional[Observation]:
        """Command target and wait for its observation; None after settle_timeout."""
        with self._cond:
            self._detector = SettleDetector(self.settle, self._time_offset_ns())
            self._detector.start(target)
            self._observation = None
            self._joint_states = self._poses = 0
            self._reached = None
        deadline = time.monotonic() + self.settle_timeout
        self._command(target)
        next_send = time.monotonic() + self.resend_period
        with self._cond:
            while self._observation is None:
                now = time.monotonic()
                if now >= deadline:
                    return None
                if now >= next_send:
                    # A command sent before the robot's subscription was matched is lost.
                    self._cond.release()
                    try:
                        self._command(target)
                    finally:
                        self._cond.acquire()
                    next_send = now + self.resend_period
                self._cond.wait(min(deadline, next_send) - now)
            return self._observation

    def _observe_one(self, target: np.ndarray) -> np.ndarray:
        started = time.monotonic()
        for _ in range(_ATTEMPTS):
            observation = self._attempt(target)
            if observation is not None:
                break
        else:
            with self._cond:
                reason = self._failure(target)
            raise ArmTimeout(f'no observation of configuration {np.round(target, 4).tolist()} '
                             f'in {_ATTEMPTS} attempts of {self.settle_timeout:g} s: {reason}')
        done = time.monotonic()
        self.target_times.append(done - started)
        self.settle_times.append(done - (self._reached or started))
        self.samples += 1
        self._measured.append(observation)
        return self._at_node(observation, target)

    def _at_node(self, observation: Observation, target: np.ndarray) -> np.ndarray:
        """Return the observed pose at the node: corrected to first order, or counted."""
        if self.derivative is not None:
            return correct_to_node(observation, target, self.derivative(observation.q))
        residual = float(np.max(np.abs(observation.q - target)))
        if residual > 0:
            self.uncorrected += 1
            self.largest_residual = max(self.largest_residual, residual)
        return observation.T

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Move to each configuration of q (N, n) in turn; return the observed poses (N, 4, 4)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return np.stack([self._observe_one(row) for row in q])

    def take_measured(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return and forget the measured joints (M, n) and raw poses (M, 4, 4) so far."""
        taken, self._measured = self._measured, []
        self.measured_taken += len(taken)
        if not taken:
            return np.empty((0, 0)), np.empty((0, 4, 4))
        return np.stack([o.q for o in taken]), np.stack([o.T for o in taken])

    def report(self) -> str:
        """Say how the observations were taken: time per target, residuals attributed."""
        times = np.array(self.target_times) if self.target_times else np.zeros(1)
        settle = np.array(self.settle_times) if self.settle_times else np.zeros(1)
        text = (f'{np.mean(times):.2f} s per target (max {np.max(times):.2f} s), of which '
                f'{np.mean(settle):.2f} s (max {np.max(settle):.2f} s) after the joints '
                'reached it')
        if self.uncorrected:
            text += (f'; {self.uncorrected} observations attributed to their node without a '
                     f'first-order correction (no model yet), residual up to '
                     f'{self.largest_residual:.2g} rad')
        if self.measured_taken:
            text += (f'; {self.measured_taken} raw observations at their measured joints '
                     'refined the model')
        return text
