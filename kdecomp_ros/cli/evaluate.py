"""`kdecomp evaluate`: a saved model's error on the pairs of a recorded bag."""

from pathlib import Path

from .common import output_dir
from ..analysis.model_error import write_model_error
from ..calibration.bag_pairs import pair_streams, read_streams
from ..core.model_io import load_model
from ..errors import user_file_error
from ..experiments.bag_fit import estimate_offset
from ..recording.recover import needs_recovery, recover

NAME = 'evaluate'
HELP = "a model's error on a recorded bag's pairs: plots against time and joints, report.md"


def add_arguments(parser) -> None:
    """Options of `kdecomp evaluate`."""
    parser.add_argument('model', metavar='MODEL', type=Path, help='model file (.npz)')
    parser.add_argument('bag', metavar='BAG_DIR', type=Path, help='rosbag2 directory')
    parser.add_argument('--out', type=Path, default=Path('evaluate_output'),
                        help='directory for plots + report (default: evaluate_output/)')
    parser.add_argument('--pose-time-offset', type=float, metavar='MS',
                        help='lag of the pose stamps behind their capture, ms '
                             '(default: estimated with the model)')


def run(args) -> int:
    """Pair the bag's streams as the learner does, score the model, write the report."""
    try:
        model = load_model(args.model)
    except FileNotFoundError as exc:
        raise user_file_error(args.model, exc, 'read the model') from None
    out = output_dir(args.out)
    bag = args.bag
    if needs_recovery(bag):
        bag = out / 'recovered_bag'
        report = recover(args.bag, bag)
        print(f'{args.bag} was not finalised (recorder killed?): recovered '
              f'{report.messages} messages to {bag}')
    streams = read_streams(bag, model.joint_names)
    if args.pose_time_offset is None:
        offset = estimate_offset(streams, model) or 0.0
    else:
        offset = args.pose_time_offset / 1000.0
    stamps, q, T = pair_streams(streams, offset)
    t = (stamps - stamps[0]) * 1e-9
    summary = write_model_error(model, t, q, T, model.joint_names, out,
                                f'{args.model} on {args.bag}')
    print(f'{len(q)} pairs (pose time offset {offset * 1000:.2f} ms): mean '
          f'{summary["mean_mm"]:.4g} mm, 95 % {summary["q95_mm"]:.4g} mm, max '
          f'{summary["max_mm"]:.4g} mm')
    print(f'wrote {out / "report.md"}, error_vs_time.png, error_vs_joints.png')
    return 0
