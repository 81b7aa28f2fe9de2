"""`kdecomp demo`: the live recalibration scenario, end to end, recorded and analysed."""

from pathlib import Path

from .common import output_dir
from ..demo.scenario import FULL, QUICK, run_demo

NAME = 'demo'
HELP = ('run sim_arm, learner, evaluator and recorder; offline phase, then a 0.4 m tool '
        '(N2-only) and +10 deg encoders (concurrent); write the bag, plots and report.md')


def add_arguments(parser) -> None:
    """Options of `kdecomp demo` (all optional: sane defaults)."""
    parser.add_argument('--out', type=Path, default=Path('demo_output'),
                        help='output directory (default: demo_output/)')
    parser.add_argument('--quick', action='store_true',
                        help='shortened schedule (about a minute), as used by the tests')
    parser.add_argument('--domain-id', type=int, choices=range(0, 233), metavar='[0-232]',
                        help='ROS_DOMAIN_ID for the private graph (default: a free one)')


def run(args) -> int:
    """Run the demo; Ctrl-C stops every node cleanly."""
    try:
        run_demo(output_dir(args.out), QUICK if args.quick else FULL, args.domain_id)
    except KeyboardInterrupt:
        print('\ninterrupted: all nodes stopped', flush=True)
        return 130
    return 0
