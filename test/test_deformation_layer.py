"""The deformation layer: rigid transforms at chain ends and joint offsets beside the weights."""

from kdecomp_ros.core.arm import add_pose_noise, SimulatedArm
from kdecomp_ros.core.deformation_layer import Bake, DeformationLayer, TWIST
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.grid import apply_per_axis
from kdecomp_ros.core.learner import flatten_poses
from kdecomp_ros.core.metrics import pose_errors
from kdecomp_ros.core.online import OnlineLearner, pose_noise
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.fit_adapt import adapt_experiment
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest

ROBOT = load_robot('paper5')
GRID = {'psom': '5', 'trig': '3'}


def _trained(learner):
    decomp = make_decomposition(learner, ROBOT.joint_names, ROBOT.lower, ROBOT.upper,
                                GRID[learner])
    fit_offline(decomp, SimulatedArm(ROBOT))
    return decomp


def _test_error_mm(decomp, robot, count=300):
    q = ROBOT.random_configurations(count, np.random.default_rng(11))
    return pose_errors(decomp.predict(q), robot.fk(q))[0].mean()


def test_per_axis_matrices_are_the_kronecker_product():
    rng = np.random.default_rng(0)
    shape, matrices = (2, 3, 4), [rng.normal(size=(m, m)) for m in (2, 3, 4)]
    W = rng.normal(size=(24, 5))
    kron = np.kron(np.kron(matrices[0], matrices[1]), matrices[2])
    np.testing.assert_allclose(apply_per_axis(W, shape, matrices), kron @ W, atol=1e-12)


@pytest.mark.parametrize('learner', ['psom', 'trig'])
def test_shifted_weights_are_the_map_at_shifted_joints_exactly(learner):
    decomp = _trained(learner)
    rng = np.random.default_rng(1)
    for chain, s in zip(decomp.chains, decomp.slices):
        q = rng.uniform(ROBOT.lower[s], ROBOT.upper[s], (50, chain.n_inputs))
        delta = rng.normal(0.0, 0.2, chain.n_inputs)
        expected = chain.predict(q + delta)
        chain.weights = chain.shifted_weights(delta).reshape(chain.weights.shape)
        np.testing.assert_allclose(chain.predict(q), expected, atol=1e-12)


@pytest.mark.parametrize('chains', [[1], [0, 1]])
def test_the_jacobian_is_the_change_of_the_composed_pose(chains):
    # n2_only: places 1 and 2, joints 3-4; concurrent: every place and joint, chain 0's
    # bake with a twist on either side and its offsets at once.
    decomp = _trained('trig')
    layer = DeformationLayer(decomp, 0.1, 0.05)
    index = layer.parameters(chains)
    if chains == [1]:
        assert list(index) == [*range(TWIST, 3 * TWIST), 3 * TWIST + 3, 3 * TWIST + 4]
    q = ROBOT.random_configurations(1, np.random.default_rng(2))[0]
    J = layer.jacobian(decomp, q[None], decomp.chain_outputs(q[None]), index)[0]
    online = OnlineLearner(decomp, deformation_layer=True)
    before = decomp.predict(q[None])[0]
    eps = 1e-6
    for k, i in enumerate(index):
        dx = np.zeros(len(index))
        dx[k] = eps
        saved = [c.weights.copy() for c in decomp.chains]
        for bake in layer.bakes(dx, index, chains):
            online._bake(bake)
        change = (decomp.predict(q[None])[0] - before)[:3].ravel() / eps
        for c, W in zip(decomp.chains, saved):
            c.weights = W
        np.testing.assert_allclose(change, J[:, k], atol=1e-5)
    # All at once: chain 0 takes left @ N(q + offset) @ right in one bake, as the
    # increments one by one would.
    dx = np.random.default_rng(3).normal(0.0, 0.05, len(index))
    bakes = layer.bakes(dx, index, chains)
    assert len(bakes) == len(chains)
    for bake in bakes:
        online._bake(bake)
    fused = decomp.predict(ROBOT.random_configurations(20, np.random.default_rng(4)))
    for c, W in zip(decomp.chains, saved):
        c.weights = W
    for bake in bakes:
        for part in ({'left': bake.left}, {'right': bake.right}, {'offset': bake.offset}):
            if next(iter(part.values())) is not None:
                online._bake(Bake(bake.chain, **part))
    one_by_one = decomp.predict(ROBOT.random_configurations(20, np.random.default_rng(4)))
    np.testing.assert_allclose(fused, one_by_one, rtol=0, atol=1e-12)


@pytest.mark.parametrize('learner', ['psom', 'trig'])
def test_the_free_directions_leave_out_what_a_psom_s_misfit_alone_tells_apart(learner):
    """Joint 1's offset and a base rotation about its axis (DH z_0) do one thing."""
    decomp = _trained(learner)
    layer = DeformationLayer(decomp, 0.1, 0.05)
    index = list(layer.parameters([0, 1]))
    q = ROBOT.random_configurations(64, np.random.default_rng(5))
    free = layer.free_directions(decomp, [0, 1], q)
    np.testing.assert_allclose(free.T @ free, np.eye(free.shape[1]), atol=1e-12)
    same = np.zeros(len(index))
    same[index.index(2)], same[index.index(layer.first_offset)] = 1.0, -1.0
    J = layer.jacobian(decomp, q, decomp.chain_outputs(q), np.array(index))
    # As the robot's kinematics, trig changes not at all: kept, as every direction.
    if learner == 'trig':
        assert np.abs(J @ same).max() < 1e-9
        np.testing.assert_array_equal(free, np.eye(len(index)))
        return
    # The PSOM's interpolation error alone tells it (by 4e-3 of the largest change): left out,
    # with each chain's first and last joint against a rotation about its axis at that end
    # (joints 1, 3, 4 and 5).  Nothing else: the tool's translation, for one, is free.
    assert 0 < np.abs(J @ same).max() < 1e-2 * np.abs(J).max()
    assert np.linalg.norm(free.T @ same) < 1e-2 * np.linalg.norm(same)
    assert free.shape[1] == len(index) - 4
    tool = np.zeros(len(index))
    tool[index.index(2 * TWIST + 3)] = 1.0
    np.testing.assert_allclose(free @ (free.T @ tool), tool, atol=1e-2)


def test_concurrent_learns_an_encoder_shift_of_a_wide_range_psom_from_a_trajectory():
    """ur5 PSOM, 8 nodes per joint: the layer's repeated numbers would fit its misfit."""
    ur5 = load_robot('ur5')
    decomp = make_decomposition('psom', ur5.joint_names, ur5.lower, ur5.upper, '8')
    fit_offline(decomp, SimulatedArm(ur5))
    shifted = ur5.with_encoder_offset(np.full(6, np.radians(5.0)))
    rng = np.random.default_rng(0)
    q, _ = motion_stream(Motion('trajectory'), ur5, 4000, rng)
    T = add_pose_noise(shifted.fk(q), 0.0002, np.radians(0.05), rng)
    test = ur5.random_configurations(300, np.random.default_rng(11))
    # The oracle: the offline model with the true offsets baked in.
    ideal = make_decomposition('psom', ur5.joint_names, ur5.lower, ur5.upper, '8')
    for chain, trained in zip(ideal.chains, decomp.chains):
        chain.weights = trained.shifted_weights(np.full(len(chain.grid), np.radians(5.0)))
    online = OnlineLearner(decomp)
    for qi, Ti in zip(q, T):
        online.learn(qi, Ti, 'concurrent')
    error = pose_errors(decomp.predict(test), shifted.fk(test))[0].mean()
    best = pose_errors(ideal.predict(test), shifted.fk(test))[0].mean()
    # 3.2 mm (4.2x) while the layer's repeated numbers were fitted too (4.8 after 3,000
    # samples); 0.84 (1.09x) without.
    assert online.counters['unexplained_shifts'] == 0, online.counters
    assert error < 1.5 * best, (error, best)


@pytest.mark.parametrize('learner', ['psom', 'trig'])
@pytest.mark.parametrize('deformation', ['tool', 'encoder'])
def test_n2_only_learns_a_tool_or_offset_everywhere_from_a_trajectory(learner, deformation):
    # 1000 samples of a trajectory (9 s of motion): the layer's handful of numbers is
    # right everywhere, where the weights alone correct only where the arm went.  The
    # model is then as good as it was offline on the intact robot.
    robot = (ROBOT.with_tool([0.1, 0.0, 0.0]) if deformation == 'tool'
             else ROBOT.with_encoder_offset(np.radians([0, 0, 0, 5.0, -3.0])))
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 1000, np.random.default_rng(3))
    offline = _test_error_mm(_trained(learner), ROBOT)
    errors = {}
    for layer in (True, False):
        decomp = _trained(learner)
        online = OnlineLearner(decomp, deformation_layer=layer)
        for qi, Ti in zip(q, robot.fk(q)):
            online.learn(qi, Ti, 'n2_only')
        errors[layer] = _test_error_mm(decomp, robot)
    print(learner, deformation, offline, errors)
    assert errors[True] < offline + 0.05
    assert errors[True] < errors[False] / 10.0


def test_a_shift_the_layer_cannot_explain_opens_the_weights():
    # Encoder offsets in N1 are beyond what n2_only's layer (N2's ends and joints) holds:
    # after 2 x shift_run samples the weights learn too, as without the layer.
    robot = ROBOT.with_encoder_offset(np.radians([4.0, -3.0, 2.0, 0.0, 0.0]))
    q = ROBOT.random_configurations(400, np.random.default_rng(4))
    decomp = _trained('trig')
    online = OnlineLearner(decomp, deformation_layer=True)
    before = [c.weights.copy() for c in decomp.chains]
    for qi, Ti in zip(q, robot.fk(q)):
        online.learn(qi, Ti, 'n2_only')
    assert online.counters['shifts'] == 1 and online.counters['unexplained_shifts'] == 1
    assert np.array_equal(before[0], decomp.chains[0].weights)
    assert _test_error_mm(decomp, robot) < 0.5 * _test_error_mm(_trained('trig'), robot)


@pytest.mark.parametrize('mode', ['n2_only', 'concurrent'])
def test_an_intact_robot_is_left_alone(mode):
    # Noisy samples of the robot as it was: no shift and no drift, so only the trusted
    # layer learns, and its few numbers average the noise instead of fitting it into the map.
    rng = np.random.default_rng(5)
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 3000, rng)
    T = ROBOT.fk(q)
    T[:, :3, 3] += rng.normal(0.0, 2e-4, (len(q), 3))
    decomp = _trained('trig')
    start = _test_error_mm(decomp, ROBOT)
    online = OnlineLearner(decomp, deformation_layer=True)
    before = [c.weights.copy() for c in decomp.chains]
    for qi, Ti in zip(q, T):
        online.learn(qi, Ti, mode)
    assert online.counters['shifts'] == 0 and online.counters['drifts'] == 0
    assert online.counters['refits'] == 0          # the concurrent weights stay closed too
    assert online.counters['layer_refits'] == 0    # the trusted layer is not refitted
    assert _test_error_mm(decomp, ROBOT) < start + 0.02
    assert not np.array_equal(before[1], decomp.chains[1].weights)     # the layer learned


def test_concurrent_learns_an_encoder_shift_with_the_layer_alone():
    # Every joint's encoder is a layer offset of a learning chain: the shift is explained,
    # the weights stay closed (no refit), and 1000 samples of a trajectory make the model
    # about as good as it was offline, where the weights alone are still mm off.
    robot = ROBOT.with_encoder_offset(np.radians([3.0, -2.0, 4.0, 5.0, -3.0]))
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 1000, np.random.default_rng(6))
    errors, counters = {}, {}
    for layer in (True, False):
        decomp = _trained('trig')
        online = OnlineLearner(decomp, deformation_layer=layer)
        for qi, Ti in zip(q, robot.fk(q)):
            online.learn(qi, Ti, 'concurrent')
        errors[layer], counters[layer] = _test_error_mm(decomp, robot), online.counters
    print(errors)
    assert counters[True]['shifts'] == 1 and counters[True]['unexplained_shifts'] == 0
    assert counters[True]['refits'] == 0 and counters[False]['refits'] > 0
    assert errors[True] < 0.05
    assert errors[True] < errors[False] / 10.0


def test_a_large_shift_is_refitted_to_the_last_samples_until_converged():
    # Encoders off by up to 10 deg (130 mm): the layer's Kalman steps, linearised far from
    # the solution, leave it mm off after 400 samples of a trajectory; Gauss-Newton steps
    # over the recent samples relinearise, and stop once a step is within the noise.
    robot = ROBOT.with_encoder_offset(np.radians([6.0, -5.0, 8.0, 10.0, -6.0]))
    rng = np.random.default_rng(8)
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 400, rng)
    T = robot.fk(q)
    T[:, :3, 3] += rng.normal(0.0, 2e-4, (len(q), 3))
    errors, counters = {}, {}
    for every in (50, 0):
        decomp = _trained('trig')
        online = OnlineLearner(decomp, refit_every=every)
        for qi, Ti in zip(q, T):
            online.learn(qi, Ti, 'concurrent')
        errors[every], counters[every] = _test_error_mm(decomp, robot), online.counters
    assert counters[50]['shifts'] == 1 and counters[50]['unexplained_shifts'] == 0
    assert 1 <= counters[50]['layer_refits'] < len(q) // 50       # they stopped
    assert counters[0]['layer_refits'] == 0
    assert errors[50] < 0.3
    assert errors[50] < errors[0] / 4.0


def test_the_refits_run_without_a_lag_estimate():
    # lag_window=0: no sample has a pose velocity and there is no residual lag to report.
    robot = ROBOT.with_encoder_offset(np.radians(5.0))
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 400, np.random.default_rng(3))
    decomp = _trained('trig')
    online = OnlineLearner(decomp, lag_window=0)
    for qi, Ti in zip(q, robot.fk(q)):
        online.learn(qi, Ti, 'concurrent')
    assert online.counters['layer_refits'] >= 1 and online.residual_lag is None
    assert _test_error_mm(decomp, robot) < 0.05


def test_a_drift_under_the_shift_limit_opens_the_trusted_layer():
    # A 5 mm tool is no shift (the outlier limit is 20 mm on a fresh model); concurrent
    # learning's trusted layer sees innovations above the noise, so it is opened to their
    # level and learns the tool in a few hundred samples.
    robot = ROBOT.with_tool([0.005, 0.0, 0.0])
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 1000, np.random.default_rng(7))
    decomp = _trained('trig')
    start = _test_error_mm(decomp, robot)
    online = OnlineLearner(decomp, deformation_layer=True)
    for qi, Ti in zip(q, robot.fk(q)):
        online.learn(qi, Ti, 'concurrent')
    assert online.counters['shifts'] == 0 and online.counters['drifts'] == 1
    assert start > 4.0
    assert _test_error_mm(decomp, robot) < 0.2


def test_concurrent_learning_after_n2_only_reopens_what_the_layer_was_sure_of():
    # An encoder shift in N1 under n2_only: along 100 samples the layer fits it with N2's
    # numbers, sure of the wrong values.  Concurrent learning then opens the layer (other
    # chains) and refits it to its samples; without the refits its Kalman steps, linearised
    # at the wrong values, are still converging after 2,000 samples (2.6 mm; before the
    # rotation entries were weighted by their noise, a new region reopened it: 0.27 mm).
    robot = ROBOT.with_encoder_offset(np.radians(10.0))
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 2000, np.random.default_rng(1))
    errors, counters = {}, {}
    for every in (50, 0):
        decomp = _trained('trig')
        online = OnlineLearner(decomp, deformation_layer=True, refit_every=every)
        for k, (qi, Ti) in enumerate(zip(q, robot.fk(q))):
            online.learn(qi, Ti, 'n2_only' if k < 100 else 'concurrent')
        errors[every], counters[every] = _test_error_mm(decomp, robot), online.counters
    assert counters[50]['shifts'] == 1 and counters[50]['layer_refits'] >= 1
    assert counters[0]['shifts'] == 1 and counters[0]['layer_refits'] == 0
    assert errors[0] < 5.0
    assert errors[50] < 0.01


def test_pose_noise_is_the_variance_of_a_tracker_s_noise():
    # The flattened pose's 12 numbers under add_pose_noise (the simulated tracker's): the
    # rotation entries' variance relative to a position's is on average what pose_noise
    # says (each entry's depends on the orientation).
    position_std, orientation_std = 2e-4, np.radians(0.05)
    T = ROBOT.fk(ROBOT.random_configurations(20000, np.random.default_rng(0)))
    noisy = add_pose_noise(T, position_std, orientation_std, np.random.default_rng(1))
    variances = np.var(flatten_poses(noisy) - flatten_poses(T), axis=0) / position_std ** 2
    expected = pose_noise(position_std, orientation_std)
    rotation = np.ones(12, bool)
    rotation[3::4] = False
    np.testing.assert_allclose(variances[~rotation], expected[~rotation], rtol=0.05)
    assert variances[rotation].mean() == pytest.approx(expected[rotation].mean(), rel=0.03)
    assert expected[rotation].mean() > 10.0


def test_weighting_the_rotation_by_its_noise_lowers_the_layer_s_floor_on_a_trajectory():
    # The intact robot, a noisy trajectory (0.2 mm / 0.05 deg): the trusted layer learns
    # only noise, less of it when the rotation entries count at their noise (the default)
    # than when they count like the positions (pose_noise's ratio 1).
    curves = {}
    equal = {'noise_orientation_std': 1e-3 * 1.5 ** 0.5}
    for name, options in (('weighted', {}), ('equal', equal)):
        result = adapt_experiment(ROBOT, 'none', 'concurrent', 2000, grid=GRID['trig'],
                                  learner='trig', eval_every=500, test_size=300,
                                  motion=Motion('trajectory'), noise_position_mm=0.2,
                                  noise_orientation_deg=0.05, online=options)
        curves[name] = np.array([e for _, e in result['curve'][1:]])
    assert np.all(np.isfinite(curves['weighted'])) and np.all(curves['weighted'] < 0.05)
    assert curves['weighted'].mean() < 0.75 * curves['equal'].mean()
