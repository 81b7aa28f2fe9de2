"""`kdecomp reproduce`: the paper's Table I and Figs. 2-10 as CSV, PNG and Markdown."""

import sys

from .common import output_dir, positive_int
from ..core.grid import SPACINGS

NAME = 'reproduce'
HELP = "reproduce the paper's Table I and figures (CSV + PNG + Markdown per experiment)"

CHOICES = ('table1', 'fig2', 'fig5', 'fig6', 'fig7', 'fig8', 'fig9', 'fig10', 'all')


def add_arguments(parser) -> None:
    """Options of docs/DESIGN.md's `kdecomp reproduce`."""
    parser.add_argument('experiment', choices=CHOICES,
                        help='what to reproduce (fig2 also writes figs. 3 and 4)')
    parser.add_argument('--out', required=True, help='output directory (created if needed)')
    parser.add_argument('--quick', action='store_true',
                        help='small grids, few samples and seeds: a CI-sized run')
    parser.add_argument('--seeds', type=positive_int,
                        help='repetitions (test sets / streams) instead of the mode default')
    parser.add_argument('--spacing', choices=SPACINGS, default='chebyshev',
                        help='PSOM node spacing of the offline experiments')
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')


def run(args) -> int:
    """Run the experiments and print where the files are."""
    from ..reproduce.runner import EXPERIMENTS, run_experiments
    names = list(EXPERIMENTS) if args.experiment == 'all' else [args.experiment]

    def progress(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    command = 'kdecomp reproduce ' + ' '.join(
        [args.experiment, '--out', args.out] + (['--quick'] if args.quick else [])
        + ([f'--seeds {args.seeds}'] if args.seeds else [])
        + ([f'--spacing {args.spacing}'] if args.spacing != 'chebyshev' else []))
    summary = run_experiments(names, output_dir(args.out), quick=args.quick, seeds=args.seeds,
                              spacing=args.spacing, progress=None if args.quiet else progress,
                              command=command, label=args.experiment)
    for name, info in summary['experiments'].items():
        print(f'{name:<7} {info["wall_seconds"]:8.1f} s')
    print(f'total   {summary["wall_seconds"]:8.1f} s -> {args.out}')
    return 0
