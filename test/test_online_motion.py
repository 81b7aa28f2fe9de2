"""Online learning on real robot motion: trajectories, stamp errors, noise, guards (issue 11)."""

from kdecomp_ros.core import online as online_module
from kdecomp_ros.core.arm import add_pose_noise, SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.metrics import pose_errors
from kdecomp_ros.core.online import OnlineLearner, revolute_span
from kdecomp_ros.core.replay import ReplayMemory
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.fit_adapt import adapt_experiment, evaluate, online_setting
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest

NOISE = {'noise_position_mm': 0.2, 'noise_orientation_deg': 0.05}
GRID = {'psom': '5', 'trig': '3'}


@pytest.fixture(scope='module')
def paper5():
    return load_robot('paper5')


def _run(robot, learner, deformation, mode, samples, motion='trajectory', stamp_ms=0.0,
         noise=True):
    return adapt_experiment(robot, deformation, mode, samples, grid=GRID[learner],
                            learner=learner, eval_every=1000,
                            motion=Motion(motion, stamp_error_ms=stamp_ms),
                            **(NOISE if noise else {}))


def _errors(result):
    return np.array([e for _, e in result['curve']])


def test_trajectory_moves_smoothly_within_the_ranges(paper5):
    motion = Motion('trajectory', segment_s=1.5, joint_speed=1.0, sample_hz=117.0)
    paired, observed = motion_stream(motion, paper5, 2000, np.random.default_rng(0))
    assert np.array_equal(paired, observed)
    assert np.all(observed >= paper5.lower) and np.all(observed <= paper5.upper)
    steps = np.abs(np.diff(observed, axis=0))
    assert steps.max() <= 1.0 / 117.0 + 1e-12      # each joint clipped to 1 rad/s
    # A new target every 1.5 s: the arm travels far over the stream, not a jitter.
    assert np.ptp(observed, axis=0).min() > 0.5 * (paper5.upper - paper5.lower).min()


def test_stamp_error_pairs_the_joint_state_of_another_time(paper5):
    # 3 samples at 117 Hz: the joint state paired with pose i is the one of pose i - 3.
    late = Motion('trajectory', stamp_error_ms=3000.0 / 117.0)
    paired, observed = motion_stream(late, paper5, 500, np.random.default_rng(1))
    assert np.allclose(paired[3:], observed[:-3])
    early = Motion('trajectory', stamp_error_ms=-3000.0 / 117.0)
    paired, observed = motion_stream(early, paper5, 500, np.random.default_rng(1))
    assert np.allclose(paired[:-3], observed[3:])


def test_bad_motion_settings_are_refused():
    with pytest.raises(ValueError, match='trajectory'):
        Motion('random', stamp_error_ms=4.0)
    with pytest.raises(ValueError, match='joint_speed'):
        Motion('trajectory', joint_speed=0.0)
    with pytest.raises(ValueError, match='motion'):
        Motion('zigzag')


@pytest.fixture(scope='module')
def tool_runs(paper5):
    """Tool +0.1 m, n2_only, trajectory, noise, 10,000 samples, stamp error 0 / +4 / -4 ms."""
    return {(learner, stamp): _run(paper5, learner, 'tool:0.1', 'n2_only', 10000,
                                   stamp_ms=stamp)
            for learner in ('psom', 'trig') for stamp in (0.0, 4.0, -4.0)}


@pytest.mark.parametrize('learner, limit_mm', [('psom', 1.0), ('trig', 0.3)])
def test_n2_only_follows_a_tool_on_a_trajectory(tool_runs, learner, limit_mm):
    result = tool_runs[learner, 0.0]
    assert 95.0 < result['curve'][0][1] < 105.0
    assert result['mean_mm'] <= limit_mm


@pytest.mark.parametrize('stamp', [4.0, -4.0])
def test_stamp_error_costs_at_most_twice_the_error(tool_runs, stamp):
    assert tool_runs['psom', stamp]['mean_mm'] <= 2.0 * tool_runs['psom', 0.0]['mean_mm']
    # trig is exact at 0 ms (hundredths of a mm), while 4 ms at 1 rad/s is 4 mrad of joint
    # error per moving joint, a bias of the data: it must still meet the tool limit.
    assert tool_runs['trig', stamp]['mean_mm'] <= 0.3
    for learner in ('psom', 'trig'):
        assert np.all(np.isfinite(_errors(tool_runs[learner, stamp])))


def test_trig_concurrent_never_diverges_with_stamp_error(paper5):
    # Today's trig RLS reached 1e39 mm on this stream (issue 11).
    result = _run(paper5, 'trig', 'tool:0.1', 'concurrent', 20000, stamp_ms=4.0)
    errors = _errors(result)
    assert np.all(np.isfinite(errors))
    assert errors[1:].max() <= max(2.0 * errors[0], errors[0] + 0.5)


@pytest.mark.parametrize('stamp_ms', [4.0, -4.0])
def test_a_residual_lag_is_estimated_and_undone(paper5, stamp_ms):
    # 4 ms at 1 rad/s is mm of pose error no map averages out: estimated from the
    # residuals' level for the weights (core.residual_lag), beside its numbers by the
    # deformation layer, whose estimate converges more slowly along the trajectory.
    def run(**online):
        return adapt_experiment(paper5, 'none', 'concurrent', 3000, grid='3', learner='trig',
                                eval_every=3000, online=online,
                                motion=Motion('trajectory', stamp_error_ms=stamp_ms), **NOISE)
    weights, kept = run(deformation_layer=False), run(lag_window=0, deformation_layer=False)
    assert weights['residual_lag_ms'] == pytest.approx(stamp_ms, abs=0.3)
    assert kept['residual_lag_ms'] is None
    assert weights['mean_mm'] < 0.5 * kept['mean_mm']
    layered, kept = run(), run(lag_window=0)
    assert layered['residual_lag_ms'] == pytest.approx(stamp_ms, abs=0.5)
    assert layered['mean_mm'] < 0.5 * kept['mean_mm']


@pytest.mark.parametrize('stamp_ms', [4.0, -4.0])
def test_the_layer_s_lag_is_unbiased_on_noise_free_poses(paper5, stamp_ms):
    # Moving samples are weighed by their step to the neighbour the lag is undone with;
    # weighed by the step to the sample before, a lag of +4 ms ended at 3.67 ms (0.018 mm
    # after 3,000 samples), -4 ms at -4.0.
    motion = Motion('trajectory', stamp_error_ms=stamp_ms)
    result = adapt_experiment(paper5, 'none', 'concurrent', 2000, grid='3', learner='trig',
                              eval_every=2000, motion=motion)
    assert result['residual_lag_ms'] == pytest.approx(stamp_ms, abs=0.05)
    assert result['mean_mm'] < 0.005


def test_a_fast_start_after_a_rest_is_no_shift_once_the_lag_is_known(paper5):
    # At sample 4,037 of this stream every joint starts at 1 rad/s after a rest.  Screened
    # with the layer's 4 ms lag still in, its residuals crossed the outlier floor: four
    # refused, a shift, the weights opened, and the model went from 0.002 to 2.3 mm.
    result = adapt_experiment(paper5, 'tool:0.1', 'n2_only', 5000, grid='3', learner='trig',
                              eval_every=500, motion=Motion('trajectory', stamp_error_ms=4.0))
    after = [error for seen, error in result['curve'] if seen >= 2500]
    assert result['shifts'] == 1                # the tool's
    assert max(after) < 0.02


@pytest.mark.parametrize('stamp_ms', [4.0, -4.0])
def test_the_live_path_s_lag_is_unbiased_on_noise_free_poses(paper5, stamp_ms):
    # As the learner node learns: the joint state paired with the joints' velocity there
    # and the pose's stamp.  Weighed by the step to the sample before, without the stamp:
    # +4 ms 4.03 ms and 0.0094 mm after 2,000 samples, -4 ms -3.78 ms and 0.018 mm.
    decomp = make_decomposition('trig', paper5.joint_names, paper5.lower, paper5.upper, '3')
    fit_offline(decomp, SimulatedArm(paper5))
    motion = Motion('trajectory', stamp_error_ms=stamp_ms)
    paired, observed = motion_stream(motion, paper5, 2000, np.random.default_rng(0))
    stamps = motion.stamps(len(paired))
    velocity = np.gradient(paired, stamps, axis=0)
    T = paper5.fk(observed)
    online = OnlineLearner(decomp)
    for k in range(len(paired)):
        online.learn(paired[k], T[k], 'concurrent', stamp=stamps[k], velocity=velocity[k])
    assert online.residual_lag * 1e3 == pytest.approx(stamp_ms, abs=0.05)
    q = paper5.random_configurations(500, np.random.default_rng(1))
    error = decomp.predict(q)[:, :3, 3] - paper5.fk(q)[:, :3, 3]
    assert np.mean(np.linalg.norm(error, axis=1)) < 0.005e-3


@pytest.fixture(scope='module')
def trig_encoder_runs(paper5):
    """trig, encoders +5 deg, concurrent, noise, 10,000 samples: trajectory and i.i.d."""
    return {motion: _run(paper5, 'trig', 'encoder:5', 'concurrent', 10000, motion=motion)
            for motion in ('trajectory', 'random')}


def test_concurrent_follows_an_encoder_shift_on_a_trajectory(trig_encoder_runs):
    # Joint Gauss-Newton refits towards a weakly trusted anchor after the shift
    # (core.online); the same anchor with full trust stalled at 5 mm.
    trajectory = trig_encoder_runs['trajectory']
    assert trajectory['curve'][0][1] > 50.0
    assert trajectory['mean_mm'] <= 2.0 * trig_encoder_runs['random']['mean_mm']


def test_the_opened_layer_weighs_moving_samples_by_the_measured_timing_error(trig_encoder_runs):
    # Weighed by the largest timing error (stamp_periods), the trajectory taught the
    # opened layer less: 1.36x the i.i.d. figure (0.0128 against 0.0094 mm); 1.13x so.
    assert (trig_encoder_runs['trajectory']['mean_mm']
            <= 1.25 * trig_encoder_runs['random']['mean_mm'])


def _psom_curve(robot, deformation, mode, samples, **online):
    """Return the curve [[0, start], [samples, end]] of a PSOM adaptation on a trajectory."""
    return adapt_experiment(robot, deformation, mode, samples, grid='5', eval_every=samples,
                            motion=Motion('trajectory'), online=online, **NOISE)['curve']


def test_psom_carries_an_encoder_correction_smoothly_where_the_trajectory_was_not(paper5):
    # A PSOM chain's basis is local: pulled only towards the old model, the regions a
    # trajectory misses keep the old error (13.2 mm here); pulled by its curvature too,
    # the correction learned where the arm went reaches them (1.7 mm; docs/LEARNERS.md).
    # (The weights alone: the deformation layer would take the encoders.)
    curved, flat = (_psom_curve(paper5, 'encoder:5', 'concurrent', 5000,
                                deformation_layer=False, **online)
                    for online in ({}, {'refit_smoothness': 0.0}))
    assert curved[0][1] > 50.0
    assert curved[-1][1] < 3.0
    assert curved[-1][1] < 0.3 * flat[-1][1]


def test_the_revolute_span_holds_a_revolute_chains_corrections_not_any(paper5):
    decomp = make_decomposition('psom', paper5.joint_names, paper5.lower, paper5.upper, '5')
    chain = decomp.chains[1]
    variances = np.full(len(chain.training_inputs()), 0.04)
    span = revolute_span(chain, variances)
    assert span.shape == (len(variances),) * 2
    assert np.mean(np.diag(span)) == pytest.approx(0.04)
    assert np.linalg.matrix_rank(span, tol=1e-9 * np.trace(span)) == 3 ** chain.n_inputs
    # The node values of sums of products of (1, cos, sin) lie in it; random ones do not.
    q = chain.training_inputs()
    correction = 0.5 + np.cos(q[:, 0] - 0.3) * np.sin(q[:, -1]) - 0.2 * np.sin(q[:, 0])
    basis, _, _ = np.linalg.svd(span)
    basis = basis[:, :3 ** chain.n_inputs]

    def off_span(values):
        return np.linalg.norm(values - basis @ (basis.T @ values)) / np.linalg.norm(values)
    assert off_span(correction) < 1e-9
    assert off_span(np.random.default_rng(0).normal(size=len(q))) > 0.3
    # 5 nodes over 2 pi (ur5) interpolate cos and sin 0.12 off: no revolute prior there.
    ur5 = load_robot('ur5')
    wide = make_decomposition('psom', ur5.joint_names, ur5.lower, ur5.upper, '5').chains[1]
    assert revolute_span(wide, np.full(len(wide.training_inputs()), 0.04)) is None


def test_psom_n2_only_spreads_what_a_trajectory_teaches_with_the_revolute_prior(paper5):
    # Prior ~ I: the local basis corrects the map only near the segments seen so far
    # (10.9 mm after 1,000 samples); with the revolute chains' corrections in the prior
    # the correction reaches the rest of the map (3.0 mm; docs/LEARNERS.md, phase 8).
    # (The weights alone: the deformation layer would take the tool at once.)
    spread, local = (_psom_curve(paper5, 'tool:0.1', 'n2_only', 1000, deformation_layer=False,
                                 **online) for online in ({}, {'revolute_prior': 0.0}))
    assert spread[0][1] > 95.0
    assert spread[-1][1] < 0.5 * local[-1][1]


def test_psom_concurrent_does_no_harm_to_an_intact_robot_on_a_trajectory(paper5):
    # The do-no-harm case with noise: the refits average the noise, they do not fit it
    # into the regions the trajectory barely excites.
    errors = _errors(_run(paper5, 'psom', 'none', 'concurrent', 10000))
    assert np.all(np.isfinite(errors))
    assert errors[1:].max() <= 1.2 * errors[0]


def test_a_psom_of_two_nodes_per_joint_has_no_curvature_to_pull(paper5):
    # Linear along every joint: its roughness is 0, and the refits pull its ridge alone.
    decomp = make_decomposition('psom', paper5.joint_names, paper5.lower, paper5.upper, '2')
    fit_offline(decomp, SimulatedArm(paper5))
    assert not np.any(decomp.chains[0].roughness())
    q = paper5.random_configurations(120, np.random.default_rng(3))
    T = paper5.with_encoder_offset(np.radians(2.0)).fk(q)
    online = OnlineLearner(decomp, refit_every=20)
    for qi, Ti in zip(q, T):
        online.learn(qi, Ti, 'concurrent')
    assert online.counters['refits'] > 0
    assert all(np.all(np.isfinite(c.weights)) for c in decomp.chains)


def _trained(paper5, learner='psom'):
    decomp = make_decomposition(learner, paper5.joint_names, paper5.lower, paper5.upper,
                                GRID[learner])
    fit_offline(decomp, SimulatedArm(paper5))
    return decomp


def _weights(decomp):
    return [c.weights.copy() for c in decomp.chains]


def test_isolated_outlier_is_refused_and_counted(paper5):
    decomp = _trained(paper5)
    online = OnlineLearner(decomp)
    q = paper5.random_configurations(100, np.random.default_rng(2))
    T = paper5.fk(q)
    for qi, Ti in zip(q[:50], T[:50]):
        assert online.learn(qi, Ti, 'n2_only')
    before = _weights(decomp)
    glitch = T[50].copy()
    glitch[:3, 3] += 0.3                            # a tracker glitch: 0.3 m off
    assert not online.learn(q[50], glitch, 'n2_only')
    assert online.counters['updates_refused'] == 1
    assert all(np.array_equal(a, c.weights) for a, c in zip(before, decomp.chains))
    assert online.learn(q[51], T[51], 'n2_only')    # the stream goes on


def test_deformation_from_the_first_sample_is_a_shift(paper5):
    decomp = _trained(paper5)
    online = OnlineLearner(decomp, shift_run=5)
    q = paper5.random_configurations(100, np.random.default_rng(6))
    tool = paper5.with_tool([0.1, 0.0, 0.0])
    learned = [online.learn(qi, Ti, 'n2_only') for qi, Ti in zip(q, tool.fk(q))]
    assert learned[:5] == [False] * 4 + [True]
    # While it adapts, a sample in a region not yet adapted may look isolated: a few only.
    assert learned[4:].count(False) <= 5
    assert online.counters['shifts'] == 1


def test_persistent_shift_is_accepted_after_a_short_run(paper5):
    decomp = _trained(paper5)
    online = OnlineLearner(decomp, shift_run=5)
    rng = np.random.default_rng(3)
    q = paper5.random_configurations(50, rng)
    for qi, Ti in zip(q, paper5.fk(q)):
        online.learn(qi, Ti, 'n2_only')
    tool = paper5.with_tool([0.1, 0.0, 0.0])
    q = paper5.random_configurations(500, rng)       # past the shift's probation (400)
    learned = [online.learn(qi, Ti, 'n2_only') for qi, Ti in zip(q, tool.fk(q))]
    assert learned[:4] == [False] * 4 and all(learned[4:])
    assert online.counters['shifts'] == 1 and online.counters['shifts_reverted'] == 0
    test = paper5.random_configurations(200, rng)
    error, _ = pose_errors(decomp.predict(test), tool.fk(test))
    assert error.mean() < 10.0                      # mm, adapted from 100 mm


def test_regions_not_yet_adapted_after_a_shift_are_learned_not_new_shifts(paper5):
    """On a trajectory after an encoder shift, entering an unvisited region is adaptation."""
    decomp = _trained(paper5)
    # The weights alone (anchor period: 3000 samples): the deformation layer would take
    # the encoders everywhere at once.
    online = OnlineLearner(decomp, deformation_layer=False)
    q, _ = motion_stream(Motion('trajectory'), paper5, 3600, np.random.default_rng(7))
    shifted = paper5.with_encoder_offset(np.radians(5.0))
    for qi, Ti in zip(q[:3000], shifted.fk(q[:3000])):
        online.learn(qi, Ti, 'concurrent')
    assert online.counters['shifts'] == 1 and online.counters['shifts_reverted'] == 0
    assert online.counters['new_regions'] >= 1, online.counters
    # After the anchor period a new deformation is a shift again.
    tool = shifted.with_tool([0.1, 0.0, 0.0])
    for qi, Ti in zip(q[3000:], tool.fk(q[3000:])):
        online.learn(qi, Ti, 'concurrent')
    assert online.counters['shifts'] == 2, online.counters


def test_a_new_deformation_soon_after_a_shift_is_a_shift_not_a_region(paper5):
    """The demo's stages: a tool, then 2,500 samples on the tool off and the encoders +10 deg."""
    decomp = _trained(paper5, 'trig')
    online = OnlineLearner(decomp, refits='sliced', noise_orientation_std=2e-3)
    rng = np.random.default_rng(11)
    q, _ = motion_stream(Motion('trajectory'), paper5, 4000, rng)
    tool = paper5.with_tool([0.4, 0.0, 0.0])
    shifted = paper5.with_encoder_offset(np.radians(np.full(paper5.n, 10.0)))
    T = add_pose_noise(np.concatenate([tool.fk(q[:2500]), shifted.fk(q[2500:])]), 1e-4, 2e-4,
                       rng)
    test = paper5.random_configurations(500, np.random.default_rng(12))
    errors = []
    for i, (qi, Ti) in enumerate(zip(q, T)):
        # The learner switches to concurrent a moment before the robot changes, as in the
        # demo.
        online.learn(qi, Ti, 'n2_only' if i < 2480 else 'concurrent')
        if i >= 2500 and (i - 2499) % 100 == 0:
            errors.append(pose_errors(decomp.predict(test), shifted.fk(test))[0].mean())
    # Within the anchor period of the tool's shift, yet a jump: a shift.  Taken for a
    # region not yet adapted (the deformation is 423 mm), this stream peaked at 912 mm and
    # ended at 0.54 mm, and the live demo under load went to 50 m; as a shift, 100 mm and
    # 0.026 mm.
    assert online.counters['shifts'] == 2, online.counters
    assert max(errors) < 200.0, errors
    assert errors[-1] < 0.1, errors


# A burst of 20 stray pairs: in the intact robot's stream, and in the stream of the robot with a
# tool, where the fresh model's first samples are a shift and the burst falls inside its anchor
# period (replay_age / 2 = 3,000 samples), in which a suspicious run is a region not yet
# adapted unless it began with a jump.
_BURSTS = {'intact': (None, 2000, 1000), 'tool': ([0.1, 0.0, 0.0], 3000, 1500)}


def _wrong_pairs_run(paper5, learner, mode, case, burst, **options):
    """Learn a trajectory with `burst` stray pairs; return (end error mm, counters)."""
    tool, samples, at = _BURSTS[case]
    robot = paper5 if tool is None else paper5.with_tool(tool)
    rng = np.random.default_rng(8)
    q, _ = motion_stream(Motion('trajectory'), paper5, samples, rng)
    T = add_pose_noise(robot.fk(q), 0.0002, np.radians(0.05), rng)
    q[at:at + burst] = (paper5.lower + paper5.upper) / 2 + 0.3
    decomp = _trained(paper5, learner)
    online = OnlineLearner(decomp, **options)          # probation: 400 samples
    for qi, Ti in zip(q, T):
        online.learn(qi, Ti, mode)
    test = paper5.random_configurations(500, np.random.default_rng(9))
    error, _ = pose_errors(decomp.predict(test), robot.fk(test))
    return error.mean(), online.counters


@pytest.mark.parametrize('case', sorted(_BURSTS))
@pytest.mark.parametrize('learner, mode', [('psom', 'n2_only'), ('psom', 'concurrent'),
                                           ('trig', 'n2_only')])
def test_a_run_of_wrong_pairs_is_undone_after_the_shift_probation(paper5, learner, mode, case):
    """A burst of pairs with a stray source's joints is a shift the stream then contradicts."""
    control, _ = _wrong_pairs_run(paper5, learner, mode, case, 0)
    error, counters = _wrong_pairs_run(paper5, learner, mode, case, 20)
    # Intact: without the probation (probation=0) the end error was 256 mm (psom n2_only),
    # 126 mm (psom concurrent) and 705 mm (trig n2_only) in phase 4 (9.1, 0.2 and 3.2 mm
    # now that the burst's end is a shift too); with it 0.15, 0.16 and 0.013 mm against
    # 0.14, 0.16 and 0.007 mm for the same stream without the burst.
    # Tool: inside the anchor period the burst was learned as a region (9.9, 180 and 2.0 mm
    # against 0.16, 0.20 and 0.012 without it) until a run whose joints teleported while the
    # tracker did not counted as a jump (0.16, 0.23 and 0.011 mm).  The burst's end is then a
    # shift too, within the probation of its start.
    assert counters['shifts_reverted'] == 1, counters
    assert error < max(1.5 * control, control + 0.1), (control, error)


def test_a_layer_refit_step_beyond_the_prior_is_not_taken(paper5, monkeypatch):
    """A stray source's burst learned as a region after the tool: no step of metres."""
    # With the jump rule off, as before the joints' teleport counted as one, the burst
    # inside the anchor period is learned as a region not yet adapted, and the layer's
    # refits of a window holding it took the weights from 3 to 2e4 in one step, then to
    # inf.  Refused, the model stays finite (180 mm: the burst is still learned; without it
    # 0.2 mm).
    monkeypatch.setattr(online_module, '_JUMP_FACTOR', 1e12)
    error, counters = _wrong_pairs_run(paper5, 'psom', 'concurrent', 'tool', 20)
    assert counters['layer_steps_refused'] >= 1, counters
    assert np.isfinite(error) and error < 500.0, error


def test_an_adaptation_worse_than_none_is_reverted_and_held():
    """ur5, tool +0.1 m, n1_only: N1 cannot hold a tool that turns with N2's joints."""
    setting = online_setting(load_robot('ur5'), 'tool:0.1', 4000, grid='3', test_size=300,
                             learner='trig', motion=Motion('trajectory', stamp_error_ms=4.0),
                             **NOISE)
    model = setting.model
    offline = _weights(model)
    start = evaluate(model, setting.q_test, setting.T_test)['mean_mm']
    online = OnlineLearner(model)
    pairs = list(zip(setting.stream, setting.poses, setting.stamps))
    for q, T, stamp in pairs[:2000]:
        online.learn(q, T, 'n1_only', stamp=stamp)
    counters = online.counters
    # Fitted along each segment, the layer's twist at N1's end was wrong elsewhere; on the
    # samples since the shift the model before it did better, and is back, exactly.
    assert counters['shifts'] == 1 and counters['adaptations_reverted'] == 1, counters
    assert counters['learning_held'] == 1.0 and counters['held_unlearnable'] > 0, counters
    for before, after in zip(offline, _weights(model)):
        np.testing.assert_array_equal(before, after)
    assert evaluate(model, setting.q_test, setting.T_test)['mean_mm'] == pytest.approx(start)
    # A switch of mode adapts afresh, and N2 holds the tool.
    for q, T, stamp in pairs[2000:]:
        online.learn(q, T, 'n2_only', stamp=stamp)
    assert counters['learning_held'] == 0.0 and counters['adaptations_reverted'] == 1, counters
    assert evaluate(model, setting.q_test, setting.T_test)['mean_mm'] < 1.0


@pytest.mark.parametrize('mode', ['n2_only', 'concurrent'])
def test_model_never_leaves_finite_values(paper5, mode):
    decomp = _trained(paper5)
    online = OnlineLearner(decomp)
    q = paper5.random_configurations(3, np.random.default_rng(4))
    tool = paper5.with_tool([0.01, 0.0, 0.0])      # below the outlier floor
    before = _weights(decomp)
    # An update that overflows (an infinite rate stands in for any cause).
    assert not online.learn(q[0], tool.fk(q[:1])[0], mode, rates=[np.inf, np.inf])
    nan_pose = paper5.fk(q[1:2])[0]
    nan_pose[0, 0] = np.nan
    assert not online.learn(q[1], nan_pose, mode)
    assert online.counters['refused_non_finite'] == 2
    assert all(np.array_equal(a, c.weights) for a, c in zip(before, decomp.chains))
    assert online.learn(q[2], tool.fk(q[2:])[0], mode)
    assert all(np.all(np.isfinite(c.weights)) for c in decomp.chains)


def test_learn_checks_shapes_and_frozen_learns_nothing(paper5):
    decomp = _trained(paper5)
    online = OnlineLearner(decomp)
    q = np.zeros(5)
    with pytest.raises(ValueError, match='learn needs'):
        online.learn(np.zeros(4), np.eye(4), 'n2_only')
    before = _weights(decomp)
    assert not online.learn(q, paper5.fk(q[None])[0], 'frozen')
    assert all(np.array_equal(a, c.weights) for a, c in zip(before, decomp.chains))
    with pytest.raises(ValueError, match='memory'):
        OnlineLearner(decomp, memory=0.0)


def test_reset_takes_a_new_model(paper5):
    online = OnlineLearner(_trained(paper5))
    other = _trained(paper5, 'trig')
    online.reset(other)
    assert online.decomp is other
    assert online.counters['updates'] == 0
    q = paper5.random_configurations(1, np.random.default_rng(5))[0]
    assert online.learn(q, paper5.with_tool([0.01, 0, 0]).fk(q[None])[0], 'n2_only')


def test_memory_keeps_a_pose_taken_at_rest_over_the_moving_ones_for_a_while():
    memory = ReplayMemory(np.zeros(2), np.ones(2), bins=2, max_age=100)
    rest, moving = np.eye(4), 2.0 * np.eye(4)
    assert memory.add(np.array([0.1, 0.1]), rest, weight=1.0)
    # The arm leaves the cell moving: its lighter samples do not replace the one at rest...
    assert not memory.add(np.array([0.2, 0.1]), moving, weight=0.02)
    q, T, weights = memory.samples(10)
    assert np.array_equal(T[0], rest) and weights[0] == 1.0
    # ...until age has discounted it below them (1 - age / max_age < 0.02).
    for _ in range(97):
        memory.add(np.array([0.9, 0.9]), moving, weight=0.02)
    assert memory.add(np.array([0.2, 0.1]), moving, weight=0.02)
    q, T, weights = memory.samples(10)
    assert len(q) == 2 and np.all(weights == 0.02)


def test_concurrent_refits_the_memory_jointly_every_few_samples(paper5):
    # replay=0: no per-sample steps, so only the joint refit over the memory can learn.
    deformed = paper5.with_encoder_offset(np.radians(1.0))
    q = paper5.random_configurations(200, np.random.default_rng(7))
    T = deformed.fk(q)

    def error_after(refit_every):
        decomp = _trained(paper5, 'trig')
        online = OnlineLearner(decomp, replay=0, refit_every=refit_every,
                               deformation_layer=False)
        for qi, Ti in zip(q, T):
            online.learn(qi, Ti, 'concurrent')
        return pose_errors(decomp.predict(q), T)[0].mean()

    start = pose_errors(_trained(paper5, 'trig').predict(q), T)[0].mean()
    assert error_after(0) == pytest.approx(start, rel=1e-6)
    assert error_after(50) < 0.3 * start
