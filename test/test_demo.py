"""`kdecomp demo --quick` end to end: the bag, the error story, the plots, no orphans."""

import os
from pathlib import Path
import subprocess
import sys

from bag_readers import read_both
from kdecomp_ros.analysis.bag_data import read_bag
from kdecomp_ros.graph.processes import allocate_domain_id
import matplotlib.image
import numpy as np
import psutil
import pytest


@pytest.fixture(scope='module')
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp('demo')
    proc = subprocess.run(
        [sys.executable, '-m', 'kdecomp_ros.cli.main', 'demo', '--quick', '--out', str(out),
         '--domain-id', str(allocate_domain_id())],
        capture_output=True, text=True, timeout=600, env=dict(os.environ))
    logs = '\n'.join(f'--- {p.name}\n{p.read_text(errors="replace")[-3000:]}'
                     for p in sorted((out / 'logs').glob('*.log')))
    assert proc.returncode == 0, f'{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}\n{logs}'
    return out, proc.stdout


def test_prints_progress_and_a_summary(demo):
    _, stdout = demo
    assert 'offline phase (Alg. 1-2)' in stdout
    assert 'Summary' in stdout and 'peak mean [mm]' in stdout


def test_bag_opens_with_both_readers(demo):
    out, _ = demo
    bags = list(out.glob('bag_*'))
    assert len(bags) == 1
    counts = read_both(bags[0])
    for topic in ('/joint_states', '/end_effector_pose', '/joint_command',
                  '/learner/predicted_pose', '/diagnostics', '/parameter_events'):
        assert counts.get(topic, 0) > 0, topic


def _stage(series, start: float, end: float):
    """Peak and last mean (mm) of a series' evaluations in [start, end)."""
    inside = (series.t >= start) & (series.t < end)
    # A STALE row (the learner did not answer the evaluator in time) has no mean: it is
    # not an evaluation.
    mean = series.values['mean_mm'][inside]
    mean = mean[np.isfinite(mean)]
    assert len(mean) >= 1, (start, end)
    return float(mean.max()), float(mean[-1])


def test_offline_phase_then_each_deformation_raised_and_adaptation_lowered_the_error(demo):
    out, _ = demo
    data = read_bag(next(out.glob('bag_*')))
    # Stages by the events themselves: a learner mode switch may come a moment after the
    # deformation it answers, in a segment of its own.
    online_at = next(t for t, text in data.events if text == 'phase online')
    tool_at = next(t for t, text in data.events if text.startswith('tool [0.4'))
    encoder_at = next(t for t, text in data.events if text.startswith('encoders +10'))
    _, online_end = _stage(data.test_set, online_at, tool_at - 0.5)
    _, tool_end = _stage(data.test_set, tool_at, encoder_at - 0.5)
    _, encoder_end = _stage(data.test_set, encoder_at, data.duration)
    # The raise is seen in the pairs' predictions made before learning them (the online
    # error's window): the deformation layer takes a deformation within a fraction of a
    # second, before the test set's next once-a-second round may come.
    tool_peak, _ = _stage(data.online, tool_at, encoder_at - 0.5)
    encoder_peak, _ = _stage(data.online, encoder_at, data.duration)
    assert online_end < 1.0
    # Each deformation raised the error, and adaptation lowered it again by at least 5x.
    assert tool_peak > 2 * online_end and tool_end * 5 <= tool_peak
    assert encoder_peak > 2 * tool_end and encoder_end * 5 <= encoder_peak
    # And down to the noise: the layer's sliced refits once took a second time what they
    # had corrected (the demo's encoder stage stalled at 1.1 mm; it ends at 0.03-0.07).
    assert tool_end < 0.5 and encoder_end < 0.5


def test_plots_and_report_exist(demo):
    out, _ = demo
    for name in ('learning_curve.png', 'online_error.png', 'joint_coverage.png'):
        path = out / name
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 200 and image.shape[1] > 400
    report = (out / 'report.md').read_text()
    assert '| segment |' in report and '![learning_curve](learning_curve.png)' in report


def test_no_process_is_left_running(demo):
    out, _ = demo
    marker = str(Path(out) / 'logs')
    left = []
    for proc in psutil.process_iter(['pid', 'cmdline']):
        try:
            if any(marker in arg for arg in proc.info['cmdline'] or []):
                left.append(proc.info)
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    assert left == []
