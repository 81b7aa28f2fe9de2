"""
Accuracy of the tracker time-offset estimate (kdecomp_ros/calibration/time_offset.py).

Usage: .venv/bin/python benchmarks/time_offset.py [--seeds 5] [--seconds 30]

The recordings of test/test_time_offset.py (ur5, joint_states 500 Hz, tracker 120 Hz with
3 % dropped frames and 0.2 mm noise, a smooth trajectory with a new target every 1-2 s at
1 rad/s), streamed into the estimator, which refines every 2 s.  Prints a Markdown table of
the error of the offset in use after `seconds` of data, per true offset and model (exact
kinematics, or a model 2-4 mm off), over the seeds.  Nothing here is asserted.
"""

import argparse
from pathlib import Path
import sys

from kdecomp_ros.calibration.time_offset import TimeOffsetEstimator
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from test_time_offset import feed, MODELS, positions_of, recording  # noqa: E402,I100


def main() -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--seconds', type=float, default=30.0)
    args = parser.parse_args()
    print('| true offset ms | model | confident | mean abs error ms | max abs error ms |')
    print('|---|---|---|---|---|')
    for offset in (0.0, 0.008, 0.025):
        for name in sorted(MODELS):
            errors, confident = [], 0
            for seed in range(args.seeds):
                estimator = TimeOffsetEstimator()
                feed(estimator, positions_of(MODELS[name]),
                     *recording(offset, args.seconds, seed=100 + seed))
                confident += estimator.confident
                errors.append(abs(estimator.offset_ms - offset * 1e3))
            print(f'| {offset * 1e3:g} | {name} | {confident}/{args.seeds} | '
                  f'{np.mean(errors):.3f} | {np.max(errors):.3f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
