"""
Hold back moving pairs while the tracker's time offset is not yet known.

A pose paired with the joints L seconds off its capture time carries an error of about
v L, v the end-effector speed: at 0.5 m/s and a tracker 8 ms late, 4 mm.  The learner
estimates L online (time_offset.py), but only once it has seen the arm move for a while;
until then, learning a moving pair whose residual that timing error could explain teaches
the model the lag, and concurrent learning then drifts the intact model by millimetres in
seconds (the demo on sim_arm's realistic streams: 0.02 -> 15 mm in 10 s).  So, until the
estimate is sure, a pair is learned only when its possible timing error (v times
`uncertainty`: the learner's max_tracker_lag, the largest lag a tracker plausibly has) is
small against its residual: at rest, or when the model is far off (a deformation: 100 mm
against a few), never when the residual is what the lag alone would make.
"""

from typing import Optional, Tuple

import numpy as np

__all__ = ['TimingGate']

# s: trackers stamped on arrival are 5-20 ms late (mocap, camera + marker, laser tracker).
UNCERTAINTY = 0.025
# m: a timing error this small is within a tracker's noise; such a pair is always learned.
FLOOR = 1e-4
# s: pairs further apart than this tell nothing about the speed between them.
MAX_GAP = 0.1


class TimingGate:
    """Decide per pair whether it may be learned before the time offset is sure."""

    def __init__(self, uncertainty: float = UNCERTAINTY, floor: float = FLOOR):
        if not (np.isfinite(uncertainty) and uncertainty >= 0.0):
            raise ValueError(f'max_tracker_lag: {uncertainty} is not a time >= 0')
        self.uncertainty = float(uncertainty)
        self.floor = float(floor)
        self.held = 0                       # pairs held back, for the status
        self._last: Optional[Tuple[int, np.ndarray]] = None

    def admits(self, stamp: int, predicted: np.ndarray, T: np.ndarray, sure: bool,
               previous: Optional[np.ndarray] = None) -> bool:
        """
        Tell whether the pair (pose T at `stamp` ns, the model's pose `predicted`) is learned.

        Always True once the offset is `sure` (or no lag is possible); the speed is the
        model's end-effector speed since the previous pair (unknown after a gap: held back).
        `previous`, the current model's pose at the previous pair's joints, makes it the
        arm's speed: the model's own change from learning in between is no motion (at
        rest, steps that correct a tenth of the residual each looked like one).
        """
        last, self._last = self._last, (stamp, predicted[:3, 3].copy())
        if sure or self.uncertainty == 0.0:
            return True
        dt = (stamp - last[0]) / 1e9 if last is not None else np.inf
        if not 0.0 < dt <= MAX_GAP:
            self.held += 1
            return False
        before = last[1] if previous is None else previous[:3, 3]
        timing_error = np.linalg.norm(predicted[:3, 3] - before) / dt * self.uncertainty
        residual = np.linalg.norm(T[:3, 3] - predicted[:3, 3])
        if timing_error <= max(self.floor, residual):
            return True
        self.held += 1
        return False
