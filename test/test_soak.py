"""
The short soak: benchmarks/soak.py for 30 s at 200 Hz (the full 10 minutes is `make soak`).

Asserts behaviour only, no speed: the learner keeps taking in the stream (most of the
learnable samples learned in every window), no error-level diagnostics, the saved model is
finite, every node stops cleanly with status 0.  The printed table is the same as the full
soak's, so a failure shows where it went wrong.
"""

import json
from pathlib import Path
import subprocess
import sys

REPO = Path(__file__).resolve().parents[1]


def test_short_soak(tmp_path):
    out = tmp_path / 'soak.json'
    run = subprocess.run([sys.executable, str(REPO / 'benchmarks' / 'soak.py'), '--minutes',
                          '0.5', '--rate', '200', '--no-load', '--json', str(out)],
                         cwd=REPO, capture_output=True, text=True, timeout=240)
    print(run.stdout, run.stderr[-3000:])
    assert run.returncode == 0
    soak = json.loads(out.read_text())['soak']
    assert len(soak['rows']) == 3
    for row in soak['rows']:
        assert row['published'] > 0
        assert row['learned_pct'] > 80.0, row
        # Every published sample is learned, thinned (200 Hz > max_learn_rate_hz), shed or
        # refused, and counted: a window runs from one learner status to the next, so only
        # the pairs in flight at its edges (a few ms of samples) may fall on the other side.
        assert row['thinned'] > 0.2 * row['published'], row
        accounted = row['learned'] + row['thinned'] + row['shed'] + row['refused']
        assert abs(accounted - row['published']) <= 0.03 * row['published'], row
        assert row['errors'] == 0, row
    assert soak['saved'] and soak['model_finite']
    assert soak['exit_codes'] == {'sim_arm': 0, 'learner': 0, 'evaluator': 0}
