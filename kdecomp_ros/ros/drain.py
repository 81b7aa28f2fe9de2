"""
Draining a subscription: take every message waiting, so a backlog is not served oldest-first.

When a node falls behind a fast stream (joint_states at 1 kHz on a loaded machine), the
executor would hand it the subscription's history one message per callback, oldest first:
the answers' latency grows to the history depth.  Inside the callback of the first message,
`drain` takes the others waiting right away (`take_message`, under SingleThreadedExecutor
and EventsExecutor alike: the executor then has no callback left to call for them), so the
node handles one batch and answers its newest messages: those published shortly before the
newest (calibration/shedding.py), so it sheds what it delayed, not what a late publisher
sent in a burst.
"""

from typing import List, Optional, Tuple

from rclpy.subscription import Subscription

from .params import as_float, as_int, as_str, ParamSpec
from ..calibration.session import LEARNING
from ..core.online import REFITS

__all__ = ['drain', 'SHEDDING_SPECS']

# The learner's knobs of what it does with a drained batch (calibration/shedding.py), and
# of keeping the thread that answers free of long refits (core/background_refit.py) or of
# learning altogether (core/learning_process.py).
SHEDDING_SPECS = [
    ParamSpec('predicted_pose_rate_hz', 0.0, 'Most predicted_pose answers per second (0: '
              'every joint state; the newest of those that arrived together when behind).',
              as_float(0.0)),
    ParamSpec('answer_window', 0.003, 'When behind, the joint states of a drained batch '
              'published within this many s of its newest are answered too, oldest first '
              '(0: the newest only; ignored with predicted_pose_rate_hz); the older ones are '
              "skipped. Publication times are the publisher's (DDS source timestamps), so a "
              "late driver's burst is not shed.", as_float(0.0)),
    ParamSpec('max_learn_rate_hz', 120.0, 'Pairs learned per second at most, by their '
              'stamps: a faster tracker is thinned evenly to it (pairs_thinned). Online '
              'learning counts its memory, anchor and probation in samples, measured at '
              '117 Hz (docs/LEARNERS.md); 0: every pair.', as_float(0.0)),
    ParamSpec('learn_buffer', 50, 'Pairs waiting to be learned, at most: when more complete '
              'at once (the learner was behind) the oldest are skipped (poses_skipped).',
              as_int(1)),
    ParamSpec('refits', 'sliced', 'Where the concurrent refits of the replay memory run: '
              'sliced (on a copy, a slice of a few ms per learned pair, its correction '
              'applied when done: deterministic, and no answer waits for a whole refit; '
              "the opened deformation layer's refits are sliced too, else whole), "
              'process (on a copy in a worker process at idle CPU priority: takes the '
              'refits off the node, but on 2 shared cores it measured a worse p99 latency, '
              'docs/BENCHMARKS.md) or in_place (holds the answers for the whole refit, '
              '~100 ms for paper5 PSOM).', as_str(tuple(REFITS))),
    ParamSpec('learning', 'in_node', 'Where online learning runs: in_node (on the thread '
              'that answers, a few pairs per batch) or process (a worker process of its '
              'own, refits in place: no answer waits for learning; the node predicts with '
              'the weights it last reported, a few ms old; refits is then unused).',
              as_str(LEARNING)),
]


def drain(subscription: Subscription, first,
          limit: int = 10_000) -> List[Tuple[object, Optional[int]]]:
    """
    Return (message, published) of `first` and of those waiting, oldest first, `limit` at most.

    `published`: when its publisher sent it (ns, the publisher's clock: DDS's source
    timestamp).  The message the executor hands the callback comes without it (EventsExecutor
    7.1.6 cannot call a callback with message info).  `limit` only bounds one batch when a
    publisher outruns even the taking (a history holds far fewer messages).
    """
    batch = [(first, None)]
    handle = subscription.handle
    with handle:
        while len(batch) < limit:
            taken = handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                break
            message, info = taken
            batch.append((message, info['source_timestamp']))
    return batch
