"""
How much noisier a moving sample is than one taken at rest, estimated from the residuals.

A timing error dt between a pose and the joint state paired with it makes a pose error of
v dt, v the pose's velocity: per pose number a variance of about tau^2 step / 12, where
step is the model's squared pose change since the last sample and tau is dt in sample
periods.  A fixed tau (`stamp_periods` 1) weighs the samples at rest up to 100x above the
moving ones on every trajectory, and so throws away most of what a trajectory shows when
the stamps are right or the lag is estimated and undone (paper8 trig, tool +0.1 m, n2_only,
10,000 samples: 1.62 mm, a least-squares fit of the same samples 0.20).  Here tau^2 is the
slope of the squared residual per pose number on step / 12 over the recent samples
(forgetting over `window`), between 0 and `ceiling` (stamp_periods^2): a lag not yet
undone shows as a slope, a right one as none.
"""

__all__ = ['MovingNoise']

# Samples the slope needs before it is used instead of the ceiling.
_MIN_SAMPLES = 50


class MovingNoise:
    """The slope tau^2 of a sample's noise variance per pose number on its step / 12."""

    def __init__(self, ceiling: float, window: float):
        if not ceiling >= 0.0:
            raise ValueError(f'ceiling must be >= 0, got {ceiling}')
        if not window >= 1.0:
            raise ValueError(f'window must be >= 1, got {window}')
        self.ceiling = float(ceiling)
        self.forgetting = 1.0 - 1.0 / float(window)
        self.reset()

    def reset(self) -> None:
        """Forget the residuals seen."""
        self._seen = 0
        # Forgetting sums of 1, x, x^2, y and x y: x = step / 12, y = |residual|^2 / 12.
        self._sums = (0.0, 0.0, 0.0, 0.0, 0.0)

    def update(self, step: float, residual_squared: float) -> None:
        """Add a sample: its step (squared pose change) and its squared residual norm."""
        x, y = step / 12.0, residual_squared / 12.0
        f = self.forgetting
        n, sx, sxx, sy, sxy = self._sums
        self._sums = (f * n + 1.0, f * sx + x, f * sxx + x * x, f * sy + y, f * sxy + x * y)
        self._seen += 1

    @property
    def slope(self) -> float:
        """Return tau^2 in use: the fitted slope clipped to [0, ceiling], else the ceiling."""
        n, sx, sxx, sy, sxy = self._sums
        spread = sxx - sx * sx / n if n > 0.0 else 0.0
        if self._seen < _MIN_SAMPLES or not spread > 0.0:
            return self.ceiling
        return min(max((sxy - sx * sy / n) / spread, 0.0), self.ceiling)
