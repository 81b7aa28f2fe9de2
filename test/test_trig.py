"""The exact trig learner: offline exactness, noise, RLS online updates, derivatives, files."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import LEARNER_TYPES, make_decomposition
from kdecomp_ros.core.model_io import load_model, save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline, learn_sample
from kdecomp_ros.core.trig import refine_jointly, TrigLearner
from kdecomp_ros.experiments.fit_adapt import adapt_experiment, fit_experiment
import numpy as np
import pytest


def _curve(result):
    return {int(s): e for s, e in result['curve']}


def test_trig_is_registered():
    assert 'trig' in LEARNER_TYPES


def test_paper8_two_chains_exact_from_163_samples():
    result = fit_experiment(load_robot('paper8'), 'trig', grid='3', chains=2, seed=0)
    assert result['samples'] <= 163
    assert result['mean_mm'] < 1e-6
    assert result['max_mm'] < 1e-5
    assert result['mean_deg'] < 1e-6


def test_paper12_three_chains_exact_from_244_samples():
    result = fit_experiment(load_robot('paper12'), 'trig', grid='3', chains=3, seed=0)
    assert result['samples'] <= 244
    assert result['mean_mm'] < 1e-6


@pytest.mark.parametrize('robot', ['ur5', 'puma560', 'iiwa14'])
def test_exact_on_real_arms_with_tool_and_encoder_offsets(robot):
    # Any DH parameters, tool and encoder offsets stay inside the model class.
    base = load_robot(robot)
    truth = base.with_tool([0.05, -0.02, 0.1]).with_encoder_offset(np.radians(7.0))
    result = fit_experiment(base, 'trig', grid='3', chains=2, truth=truth, seed=1)
    assert result['mean_mm'] < 1e-6


def test_exact_outputs_are_rigid_before_gram_schmidt():
    robot = load_robot('paper8')
    model = make_decomposition('trig', robot.joint_names, robot.lower, robot.upper, 3)
    fit_offline(model, SimulatedArm(robot))
    q = robot.random_configurations(50, np.random.default_rng(2))
    raw = model.chains[0].predict(q[:, model.slices[0]])
    R = raw[:, :3, :3]
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-10)


def test_noise_one_mm_half_degree_below_one_mm_from_2000_samples():
    # 1 mm / 0.5 deg (per axis) pose noise; 1296 + 625 = 1921 samples on equidistant grids,
    # every observed pose counted (chain 2 is swept with chain 1 at random configurations,
    # then both chains are refitted together to all 1921 poses).
    result = fit_experiment(load_robot('paper8'), 'trig', grid='6,6,6,6,5,5,5,5', chains=2,
                            spacing='equidistant', noise_position_mm=1.0,
                            noise_orientation_deg=0.5, seed=0)
    assert result['samples'] == sum(result['samples_per_chain']) + result['reference_samples']
    assert result['samples'] <= 2000
    assert result['mean_mm'] <= 1.0


def test_joint_refinement_refuses_other_learners_and_bad_shapes():
    robot = load_robot('paper8')
    psom = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 3)
    q = robot.random_configurations(10, np.random.default_rng(8))
    with pytest.raises(ValueError, match='trig learners'):
        refine_jointly(psom, q, robot.fk(q))
    trig = make_decomposition('trig', robot.joint_names, robot.lower, robot.upper, 3)
    with pytest.raises(ValueError, match='needs q'):
        refine_jointly(trig, q[:, :4], robot.fk(q))


def test_gcv_keeps_noise_free_fits_exact_and_fixed_ridge_is_used():
    rng = np.random.default_rng(3)
    robot = load_robot('paper5')
    q = rng.uniform(robot.lower[:2], robot.upper[:2], size=(200, 2))
    full = np.zeros((200, 5))
    full[:, :2] = q
    T = robot.fk(full)
    auto = TrigLearner(robot.lower[:2], robot.upper[:2], [3, 3])
    auto.fit(q, T)
    assert auto.ridge_used < 1e-9 * 200
    assert np.abs(auto.predict(q) - T).max() < 1e-10
    fixed = TrigLearner(robot.lower[:2], robot.upper[:2], [3, 3], ridge=0.5)
    fixed.fit(q, T)
    assert fixed.ridge_used > 0.1
    assert np.abs(fixed.predict(q) - T).max() > 1e-4


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match='at least 3 nodes'):
        TrigLearner([-1.0], [1.0], [2])
    with pytest.raises(ValueError, match='ridge'):
        TrigLearner([-1.0], [1.0], [3], ridge=-1.0)
    with pytest.raises(ValueError, match='forgetting'):
        TrigLearner([-1.0], [1.0], [3], forgetting=1.5)
    learner = TrigLearner([-1.0, -1.0], [1.0, 1.0], [3, 3])
    q = np.zeros((20, 2))
    q[:, 0] = np.linspace(-1, 1, 20)      # joint 1 never moves: 9 features, rank 3
    with pytest.raises(ValueError, match='do not determine'):
        learner.fit(q, np.broadcast_to(np.eye(4), (20, 4, 4)))


def test_online_tool_n2_only_below_a_tenth_of_a_mm_within_1000_samples():
    result = adapt_experiment(load_robot('paper5'), 'tool:0.4', 'n2_only', samples=1000,
                              learner='trig', eval_every=250, test_size=300, seed=0)
    assert _curve(result)[0] > 390
    assert _curve(result)[1000] <= 0.1


def test_online_encoder_concurrent_below_one_mm_within_1000_samples():
    result = adapt_experiment(load_robot('paper5'), 'encoder:10', 'concurrent', samples=1000,
                              learner='trig', eval_every=250, test_size=300, seed=0)
    curve = _curve(result)
    assert curve[0] > 50
    # The joint refits of core.online absorb the shift within 250 samples (0.11 mm), and
    # it stays absorbed (the later evaluations wander around 0.1 mm).
    assert all(curve[n] <= 1.0 for n in (250, 500, 750, 1000))


def test_n1_only_cannot_absorb_a_tool():
    # Appendix B: a right-multiplied deformation is out of reach of N1 alone, RLS or not.
    result = adapt_experiment(load_robot('paper5'), 'tool:0.4', 'n1_only', samples=500,
                              learner='trig', eval_every=250, test_size=200, seed=0)
    assert _curve(result)[500] > 50


def test_rls_covariance_stays_spd_and_bounded_after_1e5_updates():
    rng = np.random.default_rng(4)
    learner = TrigLearner([-0.8], [0.8], [3], forgetting=0.95)
    q_fit = learner.training_inputs()
    T_fit = np.broadcast_to(np.eye(4), (len(q_fit), 4, 4))
    learner.fit(q_fit, T_fit)
    eye = np.eye(4)
    for i in range(100_000):
        # Alternate rich excitation with long stretches at one configuration (no excitation
        # in two of the three directions), where plain forgetting RLS winds up.
        q = rng.uniform(-0.8, 0.8, 1) if (i // 5000) % 2 == 0 else np.array([0.3])
        learner.learn(q, eye, 1.0)
    info = learner.information
    assert np.array_equal(info, info.T)
    P = learner.covariance()
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())
    eig = np.linalg.eigvalsh((P + P.T) / 2)
    assert eig.min() > 0
    # R >= r0 I by construction, so P <= 1 / r0 (up to rounding).
    assert eig.max() <= 1.0 / learner.prior_information * (1 + 1e-9)
    np.linalg.cholesky(P)
    assert np.all(np.isfinite(learner.weights))
    assert np.abs(learner.predict(np.array([[0.1]]))[0] - eye).max() < 1e-9


def test_rate_scales_the_correction_below_the_error():
    learner = TrigLearner([-1.0], [1.0], [3])
    q = np.array([0.2])
    target = np.eye(4)
    target[:3, 3] = [0.1, 0.0, 0.0]
    before = learner.predict(q[None])[0][0, 3]
    learner.learn(q, target, 0.5)
    after = learner.predict(q[None])[0][0, 3]
    moved = (after - before) / (0.1 - before)
    assert 0.0 < moved < 0.5


def test_derivative_matches_finite_differences():
    robot = load_robot('paper8')
    model = make_decomposition('trig', robot.joint_names, robot.lower, robot.upper, 3)
    fit_offline(model, SimulatedArm(robot))
    q = robot.random_configurations(5, np.random.default_rng(5))
    h = 1e-6
    chain = model.chains[1]
    qc = q[:, model.slices[1]]
    analytic = chain.derivative(qc)
    for j in range(chain.n_inputs):
        step = np.zeros(chain.n_inputs)
        step[j] = h
        numeric = (chain.predict(qc + step) - chain.predict(qc - step)) / (2 * h)
        assert np.abs(analytic[:, j] - numeric).max() < 1e-7
    # The composed Jacobian (eq. 12) of the exact model is the true FK's derivative.
    J = model.jacobian(q)
    for i in range(robot.n):
        step = np.zeros(robot.n)
        step[i] = h
        numeric = (robot.fk(q + step) - robot.fk(q - step)) / (2 * h)
        assert np.abs(J[:, i] - numeric).max() < 1e-6


def test_model_file_roundtrip_keeps_predictions_and_rls_state(tmp_path):
    robot = load_robot('paper5')
    model = make_decomposition('trig', robot.joint_names, robot.lower, robot.upper, 4)
    fit_offline(model, SimulatedArm(robot))
    deformed = robot.with_tool([0.1, 0.0, 0.0])
    stream = robot.random_configurations(30, np.random.default_rng(6))
    for q, T in zip(stream[:20], deformed.fk(stream[:20])):
        learn_sample(model, q, T, 'concurrent')
    path = tmp_path / 'trig.npz'
    save_model(path, model)
    loaded = load_model(path)
    assert loaded.kind == 'trig'
    q_test = robot.random_configurations(50, np.random.default_rng(7))
    assert np.array_equal(model.predict(q_test), loaded.predict(q_test))
    for a, b in zip(model.chains, loaded.chains):
        assert np.array_equal(a.information, b.information)
        assert a.forgetting == b.forgetting
    for q, T in zip(stream[20:], deformed.fk(stream[20:])):
        learn_sample(model, q, T, 'concurrent')
        learn_sample(loaded, q, T, 'concurrent')
    assert np.allclose(model.predict(q_test), loaded.predict(q_test), atol=1e-12)
