"""
The offline phase over streams: command a configuration, wait for a settled observation.

`CommandedArm` is a core `Arm` for a real (or simulated) robot seen only through its
streams.  `observe` sends each target through the command callable it is given (the learner
node publishes it on `joint_command`) and waits until a paired (joints, pose) sample arrives
whose reported joints are within `settle_tolerance` of the target; the pose of that pair is
the observation.  The calibration session feeds every pair it receives to `offer`.  A
missing arm or one that never settles raises `ArmTimeout` with the reason, so the offline
phase can fail cleanly.  ROS-free: the node supplies the publisher and the worker thread.
"""

import threading
import time
from typing import Callable, Optional

import numpy as np

__all__ = ['ArmTimeout', 'CommandedArm']


class ArmTimeout(RuntimeError):
    """The arm sent no usable observation in time; the message says which case."""


class CommandedArm:
    """An `Arm` (core.arm) whose moves are joint commands and observations are stream pairs."""

    def __init__(self, command: Callable[[np.ndarray], None], settle_tolerance: float,
                 settle_timeout: float, resend_period: float = 0.5):
        self._command = command
        self.settle_tolerance = float(settle_tolerance)
        self.settle_timeout = float(settle_timeout)
        self.resend_period = float(resend_period)
        self._cond = threading.Condition()
        self._target: Optional[np.ndarray] = None
        self._pose: Optional[np.ndarray] = None
        self._seen = 0                # pairs offered since the current target was set
        self._last_q: Optional[np.ndarray] = None
        self._last_offer = 0.0          # time.monotonic() of the newest pair
        self.samples = 0

    def offer(self, q: np.ndarray, T: np.ndarray) -> None:
        """Take a synchronised pair from the robot; kept if it is the awaited observation."""
        with self._cond:
            self._seen += 1
            self._last_q = q
            self._last_offer = time.monotonic()
            if (self._target is not None and self._pose is None
                    and np.max(np.abs(q - self._target)) <= self.settle_tolerance):
                self._pose = np.array(T, dtype=float)
                self._cond.notify_all()

    def _observe_one(self, target: np.ndarray) -> np.ndarray:
        with self._cond:
            self._target = target
            self._pose = None
            self._seen = 0
        deadline = time.monotonic() + self.settle_timeout
        self._command(target)
        next_send = time.monotonic() + self.resend_period
        with self._cond:
            while self._pose is None:
                now = time.monotonic()
                if now >= deadline:
                    self._target = None
                    if self._seen == 0:
                        raise ArmTimeout('no synchronised joint_states/end_effector_pose pair '
                                         f'arrived within {self.settle_timeout:g} s')
                    silent = now - self._last_offer
                    if silent > min(1.0, self.settle_timeout / 2):
                        # Not a slow arm: one that vanished (killed, unplugged) mid-move.
                        raise ArmTimeout('the arm stopped publishing: no synchronised '
                                         'joint_states/end_effector_pose pair for the last '
                                         f'{silent:.1f} s')
                    raise ArmTimeout(f'arm did not settle within {self.settle_tolerance:g} rad '
                                     f'of {np.round(target, 4).tolist()} within '
                                     f'{self.settle_timeout:g} s (last reported '
                                     f'{np.round(self._last_q, 4).tolist()})')
                if now >= next_send:
                    # A command sent before the robot's subscription was matched is lost.
                    self._cond.release()
                    try:
                        self._command(target)
                    finally:
                        self._cond.acquire()
                    next_send = now + self.resend_period
                self._cond.wait(min(deadline, next_send) - now)
            pose, self._target = self._pose, None
        self.samples += 1
        return pose

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Move to each configuration of q (N, n) in turn; return the observed poses (N, 4, 4)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return np.stack([self._observe_one(row) for row in q])
