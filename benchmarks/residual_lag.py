"""
When the online learner's residual lag estimate comes into use during an adaptation.

Usage: .venv/bin/python benchmarks/residual_lag.py [--robot ur5] [--learner trig]
       [--deformation tool:0.1] [--mode n2_only] [--stamp-error-ms 4] [--samples 4000]
       [--every 250] [--level]

Runs `adapt_experiment` on a trajectory with 0.2 mm / 0.05 deg pose noise and the joint
states `--stamp-error-ms` off, and prints every `--every` samples the lag in use, the share
of the residuals' variance the estimate explains (it is used from MIN_EXPLAINED on), the
moving pairs in it and the pairs held for it; then the test-set curve.  The estimate is
the one the mode uses: beside the chain's weights for one learning chain
(core.lag_bias), from the residuals' level for concurrent learning (core.residual_lag:
while a deformation's error dominates the residuals, a lag explains little of them and
none is used; `--level` gives this one in every mode).  Seeded; nothing is asserted.
"""

import argparse
import sys

from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.residual_lag import MIN_EXPLAINED
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments import fit_adapt
from kdecomp_ros.experiments.motion import Motion
from online_motion import GRID, NOISE


class TracedLearner(OnlineLearner):
    """An OnlineLearner that records its lag estimate every `every` samples."""

    every = 250
    rows: list = []

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._seen = 0

    def learn(self, *args, **kwargs):
        """Learn as the OnlineLearner does, then record the estimate now and then."""
        result = super().learn(*args, **kwargs)
        self._seen += 1
        if self._seen % self.every == 0:
            beside = self.lag_bias is not None and self.lag_bias.moving
            explained, pairs = ((self.lag_bias.explained, self.lag_bias.moving) if beside
                                else (self.lag.explained, self.lag.pairs))
            self.rows.append((self._seen, self.residual_lag * 1e3, explained, pairs,
                              self.counters['held_for_lag']))
        return result


def main(argv=None) -> int:
    """Run one traced adaptation and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--robot', default='ur5')
    parser.add_argument('--learner', choices=sorted(GRID), default='trig')
    parser.add_argument('--deformation', default='tool:0.1')
    parser.add_argument('--mode', default='n2_only')
    parser.add_argument('--stamp-error-ms', type=float, default=4.0)
    parser.add_argument('--samples', type=int, default=4000)
    parser.add_argument('--every', type=int, default=250)
    parser.add_argument('--level', action='store_true',
                        help='the residual-level estimate in every mode (lag_bias off)')
    args = parser.parse_args(argv)
    TracedLearner.every = args.every
    fit_adapt.OnlineLearner = TracedLearner       # the experiment's learner, traced
    result = fit_adapt.adapt_experiment(load_robot(args.robot), args.deformation, args.mode,
                                        args.samples, grid=GRID[args.learner],
                                        learner=args.learner,
                                        eval_every=args.every, test_size=300,
                                        motion=Motion('trajectory',
                                                      stamp_error_ms=args.stamp_error_ms),
                                        online={'lag_bias': not args.level}, **NOISE)
    curve = dict(result['curve'])
    print(f'{args.robot} {args.learner}, {args.deformation}, {args.mode}, '
          f'{args.stamp_error_ms:+g} ms; a lag is used from an explained share of '
          f'{MIN_EXPLAINED:g}')
    print('| samples | lag in use ms | explained share | moving pairs | held for lag | '
          'test mean mm |')
    print('|---:|---:|---:|---:|---:|---:|')
    for seen, lag_ms, explained, pairs, held in TracedLearner.rows:
        print(f'| {seen} | {lag_ms:.2f} | {explained:.3f} | {pairs} | {held} | '
              f'{curve.get(seen, float("nan")):.3g} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
