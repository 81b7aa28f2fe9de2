"""A demo run leaves a bag from whose intact-robot online segment `fit --bag` makes trig."""

import io
import json

from kdecomp_ros.analysis.bag_data import read_bag
from kdecomp_ros.cli.main import main
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.model_io import load_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.demo.scenario import run_demo, Schedule
from kdecomp_ros.graph.processes import allocate_domain_id
import numpy as np
import pytest

# A short run: the intact robot works 20 s after the offline phase; the deformation stages
# are cut short (this test uses only the intact segment).
SHORT = Schedule(baseline=20.0, tool=200, encoder=200, stage_timeout=30.0)
# s trimmed off each end of the segment: the events are the parameter changes' recording
# times, the streams' stamps may lag them.
MARGIN = 0.5
ROBOT = load_robot('paper5')
# Mean norm of the demo's pose noise (0.1 mm per axis): 0.1 * 2 * sqrt(2 / pi) mm.
NOISE_FLOOR_MM = 0.1 * 2 * np.sqrt(2 / np.pi)


@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp('demo')
    return run_demo(out, SHORT, domain_id=allocate_domain_id(), stream=io.StringIO())


def test_trig_from_the_intact_segment_is_within_1_5x_of_the_learner(demo_bag, capsys):
    data = read_bag(demo_bag)
    online_at = next(t for t, text in data.events if text == 'phase online')
    tool_at = next(t for t, text in data.events if text.startswith('tool [0.4'))
    mean = data.test_set.values['mean_mm']
    # The learner's own error at the end of the segment: the evaluator's last result in it
    # (an evaluation whose FK query timed out on a loaded machine reports no number).
    inside = (data.test_set.t >= online_at) & (data.test_set.t < tool_at) & np.isfinite(mean)
    assert inside.any(), 'no test-set evaluation of the intact online segment'
    learner_mm = float(mean[inside][-1])
    # The demo's realistic streams: the fit pairs them as the learner does, lag estimated.
    model = demo_bag.parent / 'from_bag.npz'
    code = main(['fit', '--bag', str(demo_bag), '--robot', 'paper5', '--json',
                 '--start', str(online_at + MARGIN), '--end', str(tool_at - MARGIN),
                 '--save', str(model)])
    out, err = capsys.readouterr()
    assert code == 0, err
    result = json.loads(out)
    assert result['learner'] == 'trig' and result['test_size'] > 0
    # Held out: recorded poses, with the demo's 0.1 mm noise per axis in them (their mean
    # norm alone is 0.16 mm), so this cannot go below that floor.
    assert result['mean_mm'] <= 2 * NOISE_FLOOR_MM, result
    # On equal terms with the learner's figure: the evaluator's kind of test set, uniform in
    # the workspace against the true kinematics.
    q = ROBOT.random_configurations(1000, np.random.default_rng(0))
    fitted_mm = summarize(load_model(model).predict(q), ROBOT.fk(q))['mean_mm']
    print(f'fit --bag: {fitted_mm:.4f} mm on a uniform test set, {result["mean_mm"]:.4f} mm '
          f'held out; the learner {learner_mm:.4f} mm')
    assert fitted_mm <= 1.5 * learner_mm, (fitted_mm, learner_mm)
