"""
A lag estimated together with one chain's weights: a two-stage Kalman filter.

On a trajectory a lag of the joint states behind the poses is confounded with the map: the
pose error it makes, v lag (v the pose velocity), is nearly the same at the samples of one
segment, so a Kalman filter of the chain's weights learns it as a change of the map
wherever the arm goes, and a residual-level estimate (core.residual_lag) sees no lag left
until the deformation is learned (ur5, tool +0.1 m, n2_only, +4 ms: none used before
~3,000 samples, the adaptation 2-4x slower than at 0 ms).  The lag is a bias parameter
beside the weights, so it is estimated as Friedland's two-stage filter does (Friedland
1969, "Treatment of bias in recursive filtering"): the chain's filter runs as if there
were no lag (`base`), a sensitivity U tracks how its weights absorbed a unit of lag, and
a scalar filter estimates the lag from the base filter's innovations r against
S = U^T h + c (c: the sample's pose velocity in the chain's target space).  The weights are
then base + U lag.  A lag shows where the velocity at a configuration changes (the corners
of a trajectory), whatever the deformation still to learn: the base filter absorbs that,
and U says how much of it was the lag.  As from the residuals' level, the lag is used only
once it explains `MIN_EXPLAINED` of the base filter's innovations: a chain that cannot
express the stream (n2_only after an encoder shift in N1) would otherwise take part of its
misfit for a lag (paper5 trig, 0 ms: 3.5 ms).  Unused, it is still estimated, and U keeps
what the base filter absorbed meanwhile, so using it later loses nothing.
"""

from typing import Optional

import numpy as np

from .residual_lag import MIN_EXPLAINED

__all__ = ['LagBias']


class LagBias:
    """The lag (s) of one chain's samples, estimated beside the chain's Kalman filter."""

    def __init__(self, prior_std: float, window: float, max_lag: float):
        for name, value in (('prior_std', prior_std), ('window', window),
                            ('max_lag', max_lag)):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a finite number > 0, got {value}')
        self.prior_information = 1.0 / prior_std ** 2
        # Information forgotten per sample: a lag that wanders is followed.
        self.forgetting = 1.0 - 1.0 / max(1.0, float(window))
        self.max_lag = float(max_lag)
        self.base: Optional[np.ndarray] = None
        self.sensitivity: Optional[np.ndarray] = None
        self._weights: Optional[np.ndarray] = None
        self.reset()

    @property
    def explained(self) -> float:
        """Return the share of the base filter's innovations the lag explains (0: no data)."""
        sr, ss, rr = self._sums
        return sr ** 2 / (ss * rr) if ss > 0.0 and rr > 0.0 else 0.0

    @property
    def lag(self) -> float:
        """Return the lag in use (s): the estimate once it explains the innovations, else 0."""
        return self.estimate if self.explained >= MIN_EXPLAINED else 0.0

    def reset(self) -> None:
        """Forget the lag and the chain's filter state."""
        self.estimate = 0.0
        self.information = self.prior_information
        self.moving = 0             # steps with a velocity: none, no lag estimated
        # Forgetting sums of S . r, S . S and r . r: the share of the innovations r the
        # lag explains.
        self._sums = (0.0, 0.0, 0.0)
        self.rebase(None)

    def rebase(self, weights: Optional[np.ndarray]) -> None:
        """Start the base filter from `weights` (p, 12), nothing absorbed (None: later)."""
        self.base = None if weights is None else weights.copy()
        self.sensitivity = None if weights is None else np.zeros_like(weights)
        self._weights = self.base

    def holds(self, current: np.ndarray) -> bool:
        """Whether the chain's weights `current` are the ones the last step set."""
        return self._weights is not None and np.array_equal(current, self._weights)

    def weights(self, current: np.ndarray) -> np.ndarray:
        """
        Return the base weights for a step, rebased when `current` is not what it set.

        Anything else that moved the chain (a shift's revert, a concurrent step, a load)
        starts the base filter afresh from those weights.
        """
        if not self.holds(current):
            self.rebase(current)
        return self.base

    def transform(self, baked) -> None:
        """
        Re-express the filter for weights mapped by `baked` (affine): a layer increment.

        The base and the weights map as the chain's do; the sensitivity, a change of the
        weights per s of lag, by the linear part alone.
        """
        base = baked(self.base)
        self.sensitivity = baked(self.base + self.sensitivity) - base
        self.base = base
        self._weights = baked(self._weights)

    def snapshot(self) -> tuple:
        """Return the state a step changes (its arrays are replaced, never written)."""
        return (self.estimate, self.information, self.moving, self._sums, self.base,
                self.sensitivity, self._weights)

    def restore(self, state: tuple) -> None:
        """Undo the steps since `snapshot` (a step that made the weights non-finite)."""
        (self.estimate, self.information, self.moving, self._sums, self.base,
         self.sensitivity, self._weights) = state

    def move(self, seconds: float) -> None:
        """
        Add `seconds` to the lag (the pairing moved): same weights, base re-expressed.

        Without a velocity seen no lag was estimated, and none is made up: the pairing's
        offset was fitted to the same streams.
        """
        if not self.moving:
            return
        if self.base is not None and self.lag:
            self.base = self.base - self.sensitivity * seconds
        self.estimate += seconds

    def step(self, h: np.ndarray, gain: np.ndarray, innovation: np.ndarray,
             velocity: np.ndarray, variance: float) -> np.ndarray:
        """
        Take one Kalman step of the chain; return its weights (p, 12), lag included.

        `h` is the sample's basis (p,), `gain` the base filter's Kalman gain (p,) times the
        chain's rate, `innovation` the target minus the base prediction (12,), `velocity`
        the target's change per s of lag (12,; zero without a neighbour in time) and
        `variance` the innovation variance of one output, h^T P h + r.
        """
        self.moving += bool(np.any(velocity))
        S = h @ self.sensitivity + velocity
        self.information = (self.forgetting * self.information
                            + (1.0 - self.forgetting) * self.prior_information
                            + float(S @ S) / variance)
        self.estimate += (float(S @ (innovation - S * self.estimate)) / variance
                          / self.information)
        self.estimate = float(np.clip(self.estimate, -self.max_lag, self.max_lag))
        f = self.forgetting
        sr, ss, rr = self._sums
        self._sums = (f * sr + float(S @ innovation), f * ss + float(S @ S),
                      f * rr + float(innovation @ innovation))
        self.base = self.base + np.outer(gain, innovation)
        self.sensitivity = self.sensitivity - np.outer(gain, S)
        self._weights = self.base + self.sensitivity * self.lag
        return self._weights
