"""`kdecomp analyze`: plots and a report from a recorded run."""

from pathlib import Path

from .common import output_dir
from ..analysis.bag_data import read_bag
from ..analysis.plots import plot_all
from ..analysis.report import format_table, segment_rows, write_report
from ..recording.recover import needs_recovery, recover

NAME = 'analyze'
HELP = 'turn a recorded bag (recorder / kdecomp demo) into plots and report.md'


def add_arguments(parser) -> None:
    """Options of docs/DESIGN.md's `kdecomp analyze`."""
    parser.add_argument('bag', metavar='BAG_DIR', type=Path, help='rosbag2 MCAP directory')
    parser.add_argument('--out', required=True, type=Path, help='directory for plots + report')


def run(args) -> int:
    """Analyse the bag (recovered first if its recorder was killed); print the summary."""
    bag = args.bag
    if needs_recovery(bag):
        bag = output_dir(args.out) / 'recovered_bag'
        report = recover(args.bag, bag)
        print(f'{args.bag} was not finalised (recorder killed?): recovered '
              f'{report.messages} messages to {bag}'
              + (f'; {report.end}' if report.torn_tail else ''))
    data = read_bag(bag)
    plots = plot_all(data, output_dir(args.out))
    report = write_report(data, plots, args.out)
    print(format_table(segment_rows(data), markdown=False))
    print(f'wrote {report} and {", ".join(p.name for p in plots)}')
    return 0
