"""The summary of a recorded run: segments at events, a STALE evaluation, the time offset."""

from pathlib import Path

from kdecomp_ros import contract
from kdecomp_ros.analysis.bag_data import BagData, Series
from kdecomp_ros.analysis.report import offset_line, segment_rows
import numpy as np


def run(mean_mm, offsets_ms) -> BagData:
    t = np.arange(len(mean_mm), dtype=float)
    mean = np.array(mean_mm, dtype=float)
    metrics = {k: mean for k in contract.METRIC_KEYS}
    learner_t = np.arange(len(offsets_ms), dtype=float)
    learner = {contract.KEY_SAMPLES_LEARNED: learner_t * 100,
               contract.KEY_SAMPLES_REJECTED: 0 * learner_t,
               contract.KEY_TIME_OFFSET_MS: np.array(offsets_ms, dtype=float)}
    return BagData(path=Path('run'), duration=float(len(t)), topic_counts={},
                   test_set=Series(t, metrics), online=Series(t, metrics),
                   learner=Series(learner_t, learner), events=[(5.0, 'tool [0.1, 0, 0] m')],
                   joint_names=['j1'], joint_positions=np.zeros((1, 1)))


def test_a_stale_last_evaluation_does_not_blank_the_segment_end():
    # Seconds 0-4 intact, the evaluation at 4 s STALE (no number); the tool from 5 s.
    rows = segment_rows(run([0.2, 0.2, 0.1, 0.1, np.nan, 50.0, 20.0, 5.0], [0.0]))
    assert [r['segment'] for r in rows] == ['start', 'tool [0.1, 0, 0] m']
    assert rows[0]['end_mean_mm'] == 0.1 and rows[0]['peak_mean_mm'] == 0.2
    assert rows[1]['peak_mean_mm'] == 50.0 and rows[1]['end_mean_mm'] == 5.0


def test_the_offset_line_gives_the_last_known_value():
    assert offset_line(run([0.1], [0.0, 7.9, 8.02, np.nan])) == \
        'pose time offset in use at the end: 8.02 ms'
    assert 'not in the learner status' in offset_line(run([0.1], [np.nan]))
