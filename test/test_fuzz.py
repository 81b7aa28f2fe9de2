"""
Property-based fuzzing (hypothesis) of every message handler and parser.

Pure handlers are fuzzed directly: JointState / PoseStamped validation, the stamp
synchroniser (with clock jumps), fk_query parsing, parameter converters, robot YAML, model
files (random bytes, truncated, wrong version, wrong shapes, NaN, huge arrays, a pickle
payload).  The properties: never an exception other than the documented refusal (which has
a clear message), never a NaN learned, never a pair across a clock jump.  One live-graph
flood sends random messages through the learner's real subscriptions and checks that the
model is still finite and the evaluator's test-set error did not move.
"""

import io
import math
import pickle
import struct
import time
import zipfile

from geometry_msgs.msg import PoseStamped
from hypothesis import example, given, HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from kdecomp_ros import contract
from kdecomp_ros.calibration.stamp_sync import StampSync
from kdecomp_ros.calibration.validation import check_pose, check_range, InvalidMessage, JointMap
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import load_model, ModelFileError, save_model
from kdecomp_ros.core.robot import load_robot, robot_from_dict, RobotFileError
from kdecomp_ros.core.training import fit_offline, learn_sample
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import stamp_from_ns
from kdecomp_ros.ros.diagnostics import values_of as status_values
from kdecomp_ros.ros.fk_cdr import FkCdr
from kdecomp_ros.ros.fk_query import parse_query
from kdecomp_ros.ros.params import (as_float, as_float_list, as_int, as_int_or_list, as_str,
                                    as_str_list)
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

ROBOT = load_robot('paper5')
NAMES = ROBOT.joint_names
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
names = st.one_of(st.sampled_from(NAMES + ['elbow', '']), st.text(max_size=5))


def _trained():
    decomp = make_decomposition('psom', NAMES, ROBOT.lower, ROBOT.upper, 5)
    fit_offline(decomp, SimulatedArm(ROBOT))
    return decomp


TRAINED = _trained()


# -- joint states, poses, learning ---------------------------------------------------------

@FUZZ
@given(st.lists(names, max_size=7), st.lists(floats, max_size=7))
def test_joint_state_is_mapped_or_refused(msg_names, values):
    joints = JointMap(NAMES)
    try:
        q = joints.positions(msg_names, values)
    except InvalidMessage as exc:
        assert exc.reason and exc.detail
        return
    assert q.shape == (5,) and np.all(np.isfinite(q))
    # Every joint of ours named once, others (a gripper, a second arm) ignored.
    assert all(msg_names.count(n) == 1 for n in NAMES)
    np.testing.assert_array_equal(q, [values[msg_names.index(n)] for n in NAMES])


def pose_msg(position, quat, frame='base'):
    """Build a PoseStamped from raw numbers."""
    msg = PoseStamped()
    msg.header.frame_id = frame
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = position
    o.x, o.y, o.z, o.w = quat
    return msg


@FUZZ
@given(st.tuples(floats, floats, floats), st.tuples(floats, floats, floats, floats),
       st.sampled_from(['base', 'world', '']))
def test_pose_is_a_rigid_transform_or_refused(position, quat, frame):
    try:
        T = check_pose(pose_msg(position, quat, frame), 'base', 1e-3)
    except InvalidMessage as exc:
        assert exc.reason in {'wrong_frame', 'non_finite', 'non_unit_quaternion',
                              'position_out_of_bounds'}
        return
    assert np.all(np.isfinite(T))
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(float, 5, elements=floats), st.tuples(floats, floats, floats),
       st.tuples(floats, floats, floats, floats),
       st.sampled_from(['concurrent', 'n2_only', 'n1_only']))
def test_whatever_passes_validation_is_learned_without_nan(q, position, quat, mode):
    """The learner's path: JointMap, check_range, check_pose, then learn_sample."""
    decomp = make_decomposition('psom', NAMES, ROBOT.lower, ROBOT.upper, 5)
    for mine, theirs in zip(decomp.chains, TRAINED.chains):
        mine.weights[...] = theirs.weights
    try:
        q = JointMap(NAMES).positions(NAMES, q.tolist())
        check_range(q, ROBOT.lower, ROBOT.upper, 0.1)
        T = check_pose(pose_msg(position, quat), 'base', 1e-3)
    except InvalidMessage:
        return
    learn_sample(decomp, q, T, mode)
    assert all(np.all(np.isfinite(c.weights)) for c in decomp.chains)
    assert np.all(np.isfinite(decomp.predict(ROBOT.random_configurations(
        20, np.random.default_rng(0)))))


def test_out_of_range_joint_states_are_refused_because_they_would_wreck_the_model():
    decomp = _trained()
    with np.errstate(all='ignore'):
        learn_sample(decomp, np.full(5, 1e60), ROBOT.fk(np.zeros(5)), 'concurrent')
    assert not all(np.all(np.isfinite(c.weights)) for c in decomp.chains)   # why: NaN
    with pytest.raises(InvalidMessage) as info:
        check_range(np.full(5, 1e60), ROBOT.lower, ROBOT.upper, 0.1)
    assert info.value.reason == 'out_of_range'
    check_range(ROBOT.upper + 0.05, ROBOT.lower, ROBOT.upper, 0.1)           # inside margin


# -- stamps and clock jumps -----------------------------------------------------------------

events = st.lists(st.tuples(st.integers(0, 1), st.integers(-10 ** 10, 10 ** 10)),
                  max_size=80)


@FUZZ
@given(events, st.integers(0, 10 ** 6), st.sampled_from([0, 10 ** 9]))
def test_sync_pairs_only_close_stamps_of_one_epoch(stream_stamps, tolerance, jump_ns):
    sync = StampSync(tolerance, 10 ** 9, capacity=8, jump_ns=jump_ns)
    epoch = [0, 0]
    last = [None, None]
    now = 0
    for stream, stamp in stream_stamps:
        now = max(now, stamp)
        try:
            result = sync.add(stream, stamp, (stream, stamp, epoch[stream] + (
                1 if jump_ns and last[stream] is not None and stamp < last[stream] - jump_ns
                else 0)), now)
        except InvalidMessage as exc:
            assert exc.reason in {'duplicate_stamp', 'stamp_out_of_order', 'future_stamp'}
            assert last[stream] is not None or exc.reason == 'future_stamp'
            continue
        if result.clock_jump:
            epoch[stream] += 1
        last[stream] = stamp
        assert sync.pending(0) <= 8 and sync.pending(1) <= 8
        if result.pair is not None:
            (s0, t0, e0), (s1, t1, e1) = result.pair.first, result.pair.second
            assert (s0, s1) == (0, 1)
            assert abs(t0 - t1) <= tolerance
            assert e0 == e1, 'a pair across a clock jump'
    assert sync.jumps == sum(epoch)


def test_sync_clock_jump_rule():
    sync = StampSync(100, 10 ** 9, jump_ns=10 ** 9)
    assert sync.add(0, 50 * 10 ** 9, 'q_old', 50 * 10 ** 9).pair is None
    # The simulator restarts at t = 1 s: joint stream first.
    result = sync.add(0, 10 ** 9, 'q_new', 10 ** 9)
    assert result.clock_jump and (0, 50 * 10 ** 9) in result.dropped
    # A pose of the old epoch still in flight is dropped, never paired.
    late = sync.add(1, 50 * 10 ** 9 + 10, 'T_old', 50 * 10 ** 9)
    assert late.pair is None and late.dropped == [(1, 50 * 10 ** 9 + 10)]
    jumped = sync.add(1, 10 ** 9, 'T_new', 10 ** 9)
    assert jumped.clock_jump and jumped.pair.first == 'q_new' and jumped.pair.second == 'T_new'
    assert sync.jumps == 2
    with pytest.raises(InvalidMessage):                  # a small step back stays refused
        sync.add(0, 10 ** 9 - 500, 'q', 10 ** 9)


# -- fk_query parsing, parameters -----------------------------------------------------------

@FUZZ
@given(st.lists(names, max_size=6),
       st.lists(st.lists(floats, max_size=6), max_size=5))
def test_fk_query_is_parsed_or_refused(joint_names, points):
    msg = JointTrajectory(joint_names=joint_names,
                          points=[JointTrajectoryPoint(positions=p) for p in points])
    try:
        q = parse_query(msg, JointMap(NAMES))
    except InvalidMessage as exc:
        assert exc.reason
        return
    assert q.shape == (len(points), 5) and np.all(np.isfinite(q))


FK_CDR = FkCdr('base')


@FUZZ
@given(st.lists(names, max_size=6),
       st.lists(st.lists(floats, max_size=6), max_size=5),
       st.booleans(), st.integers(0, 400))
@example(joint_names=['\x00'], points=[], moving=False, cut=0)     # found by CI
def test_fk_query_bytes_are_read_as_the_message_says_or_left_to_it(joint_names, points,
                                                                   moving, cut):
    # The CDR reader gives the message's own names and positions, or None (the message
    # path then reads it); bytes cut short raise only what the learner's callback catches.
    msg = JointTrajectory(joint_names=joint_names, points=[JointTrajectoryPoint(
        positions=p, velocities=[1.0] * len(p) if moving else []) for p in points])
    msg.header.stamp.sec, msg.header.frame_id = 12, 'world'
    data = serialize_message(msg)
    # What the message says: a CDR string ends at its first NUL ('\x00' is sent as '').
    sent_names = list(deserialize_message(data, JointTrajectory).joint_names)
    parsed = FK_CDR.parse(data)
    if parsed is not None:
        stamp, read_names, positions = parsed
        assert stamp == (12, 0) and read_names == sent_names
        assert not (moving and any(points))          # velocities: the message path's
        assert positions.shape == (len(points), len(joint_names))
        np.testing.assert_array_equal(positions, np.array(points, dtype=float).reshape(
            len(points), len(joint_names)))
    try:
        cut_short = FK_CDR.parse(data[:cut])
    except (struct.error, UnicodeDecodeError):
        return
    if cut_short is not None:
        assert cut_short[2].shape[1] == len(cut_short[1])


values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2 ** 70, 2 ** 70), floats,
              st.text(max_size=5)),
    lambda children: st.lists(children, max_size=4), max_leaves=8)
converters = [as_float(), as_float(0.0, 10.0, low_open=True), as_int(1), as_str(),
              as_str(('a', 'b')), as_float_list(), as_float_list([3]), as_str_list(),
              as_int_or_list(1)]


@FUZZ
@given(st.sampled_from(converters), values)
def test_parameter_converters_accept_or_explain(convert, value):
    try:
        out = convert(value)
    except ValueError as exc:
        assert str(exc)
        return
    flat = out if isinstance(out, list) else [out]
    assert all(not isinstance(v, float) or math.isfinite(v) for v in flat)


# -- robot YAML ------------------------------------------------------------------------------

joint_entries = st.dictionaries(
    st.sampled_from(['name', 'a', 'alpha', 'd', 'theta', 'lower', 'upper', 'extra']),
    st.one_of(floats, st.integers(-3, 3), st.text(max_size=3), st.none()), max_size=8)
documents = st.one_of(
    values,
    st.fixed_dictionaries({'name': st.one_of(st.text(max_size=4), st.integers()),
                           'joints': st.one_of(st.lists(joint_entries, max_size=4), values)},
                          optional={'tool': values, 'other': values}))


@FUZZ
@given(documents)
def test_robot_documents_build_a_robot_or_name_the_field(data):
    try:
        robot = robot_from_dict(data, 'fuzz.yaml')
    except RobotFileError as exc:
        assert str(exc).startswith('fuzz.yaml')
        return
    T = robot.fk(np.zeros(robot.n))
    assert np.all(np.isfinite(T))


@settings(max_examples=40, deadline=None)
@given(st.binary(max_size=300))
def test_robot_files_of_random_bytes(tmp_path_factory, data):
    path = tmp_path_factory.mktemp('robot') / 'r.yaml'
    path.write_bytes(data)
    try:
        load_robot(str(path))
    except RobotFileError as exc:
        assert str(path) in str(exc)


# -- model files -----------------------------------------------------------------------------

@pytest.fixture(scope='module')
def model_bytes(tmp_path_factory):
    """Return the bytes of a trained paper5 model file."""
    path = tmp_path_factory.mktemp('model') / 'm.npz'
    save_model(path, TRAINED)
    return path.read_bytes()


def _archive(arrays: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _arrays(data: bytes) -> dict:
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        return {k: archive[k] for k in archive.files}


def _load_bytes(tmp_path, data: bytes):
    path = tmp_path / 'model.npz'
    path.write_bytes(data)
    try:
        return load_model(path)
    except ModelFileError as exc:
        assert str(path) in str(exc)
        return None


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_damaged_model_files_are_refused_clearly(tmp_path, model_bytes, data):
    kind = data.draw(st.sampled_from(['truncate', 'flip', 'random']))
    blob = bytearray(model_bytes)
    if kind == 'truncate':
        blob = blob[:data.draw(st.integers(0, len(blob) - 1))]
    elif kind == 'flip':
        for _ in range(data.draw(st.integers(1, 20))):
            blob[data.draw(st.integers(0, len(blob) - 1))] ^= data.draw(st.integers(1, 255))
    else:
        blob = bytearray(data.draw(st.binary(max_size=2000)))
    model = _load_bytes(tmp_path, bytes(blob))
    if model is not None:        # a flip inside padding, say: then the model is still sane
        assert all(np.all(np.isfinite(c.weights)) for c in model.chains)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_edited_model_archives_are_refused_or_consistent(tmp_path, model_bytes, data):
    arrays = _arrays(model_bytes)
    key = data.draw(st.sampled_from(sorted(arrays)))
    edit = data.draw(st.sampled_from(['drop', 'nan', 'shape', 'version', 'dtype', 'huge']))
    if edit == 'drop':
        del arrays[key]
    elif edit == 'nan':
        arrays[key] = np.full(arrays[key].shape, np.nan)
    elif edit == 'shape':
        arrays[key] = np.zeros(data.draw(st.lists(st.integers(0, 4), max_size=3)))
    elif edit == 'version':
        arrays['format_version'] = np.array(data.draw(st.integers(-5, 50)))
    elif edit == 'dtype':
        arrays[key] = np.array(data.draw(st.text(max_size=4)))
    else:
        arrays[key] = np.zeros((3, 1000, 1000), dtype=np.float32)    # 12 MB of the wrong thing
    model = _load_bytes(tmp_path, _archive(arrays))
    if model is not None:
        assert all(np.all(np.isfinite(c.weights)) for c in model.chains)
        q = ROBOT.random_configurations(10, np.random.default_rng(1))
        assert np.all(np.isfinite(model.predict(q)))


def test_model_file_with_a_pickle_payload_is_refused(tmp_path, model_bytes):
    """An object array in the archive would need pickle: np.load(allow_pickle=False) refuses."""

    class Boom:
        def __reduce__(self):
            return (print, ('pickle payload executed',))

    arrays = _arrays(model_bytes)
    arrays['chain0/weights'] = np.array([Boom()], dtype=object)
    path = tmp_path / 'evil.npz'
    np.savez(path, allow_pickle=True, **arrays)
    with zipfile.ZipFile(path) as archive:                 # the payload really is in there
        assert b'pickle payload executed' in archive.read('chain0/weights.npy')
    with pytest.raises(ModelFileError, match='not a readable kdecomp_ros model'):
        load_model(path)
    # A raw pickle renamed to .npz is refused too.
    raw = tmp_path / 'raw.npz'
    raw.write_bytes(pickle.dumps(Boom()))
    with pytest.raises(ModelFileError):
        load_model(raw)


# -- a flood through the learner's real subscriptions ----------------------------------------

def test_random_flood_through_the_live_learner(tmp_path):
    """Random JointState/PoseStamped/JointTrajectory at the learner: finite model, same error."""
    save_model(tmp_path / 'model.npz', TRAINED)
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    client = None
    try:
        group.start('sim_arm', {'joint_state_rate_hz': 20.0},
                    remap={'joint_states': 'sim/joint_states',
                           'end_effector_pose': 'sim/end_effector_pose'})
        group.start('learner', {'model_path': str(tmp_path / 'model.npz'),
                                'diagnostics_period': 0.5})
        group.start('evaluator', {'period': 0.5, 'test_size': 200})
        client = GraphClient(group.domain_id)
        node = client.node
        joints = node.create_publisher(JointState, 'joint_states', qos.SAMPLES)
        poses = node.create_publisher(PoseStamped, 'end_effector_pose', qos.SAMPLES)
        queries = node.create_publisher(JointTrajectory, 'learner/fk_query', qos.QUERY)
        before = status_values(client.wait_for_status(
            contract.TEST_SET_STATUS, lambda s: s.level != s.STALE, timeout=40))
        # A status proves the learner runs, not that DDS has matched our publishers to it.
        deadline = time.monotonic() + 20.0
        while min(joints.get_subscription_count(), poses.get_subscription_count()) < 1:
            assert time.monotonic() < deadline, 'the learner never subscribed the samples'
            time.sleep(0.1)
        time.sleep(1.0)
        rng = np.random.default_rng(7)
        pool = [0.0, -0.0, 1e-300, 1e300, np.nan, np.inf, -np.inf, 1e60, 3.0, 0.5]
        base = node.get_clock().now().nanoseconds
        for i in range(600):
            stamp = stamp_from_ns(base + int(rng.integers(-10 ** 10, 10 ** 10)))
            n = int(rng.integers(0, 7))
            values = [float(rng.choice(pool)) if rng.random() < 0.5 else float(rng.normal())
                      for _ in range(n)]
            js = JointState(name=[str(rng.choice(NAMES + ['x'])) for _ in range(n)],
                            position=values)
            js.header.stamp = stamp
            joints.publish(js)
            pm = pose_msg([float(rng.choice(pool)) for _ in range(3)],
                          [float(rng.choice(pool)) for _ in range(4)],
                          str(rng.choice(['base', 'world'])))
            pm.header.stamp = stamp
            poses.publish(pm)
            if i % 50 == 0:
                queries.publish(JointTrajectory(joint_names=NAMES[:int(rng.integers(0, 6))],
                                                points=[JointTrajectoryPoint(
                                                    positions=[float(rng.choice(pool))] * 3)]))
        time.sleep(2.0)
        learner = status_values(client.wait_for_status(contract.LEARNER_STATUS, timeout=10))
        assert int(learner[contract.KEY_SAMPLES_REJECTED]) > 0
        assert learner[contract.KEY_SAMPLES_LEARNED] == '0', learner   # nothing valid got through
        saved = client.call(Trigger, '/learner/save_model')
        assert saved.success, saved.message
        model = load_model(tmp_path / 'model.npz')
        assert all(np.all(np.isfinite(c.weights)) for c in model.chains)
        after = status_values(client.wait_for_status(
            contract.TEST_SET_STATUS, lambda s: s.level != s.STALE, timeout=10))
        print('flood:', learner, 'before', before['mean_mm'], 'after', after['mean_mm'])
        assert after['mean_mm'] == before['mean_mm'], (before, after, learner)
        assert all(h.alive() for h in group.nodes), group.logs()
    finally:
        if client:
            client.close()
        statuses = group.stop_all()
    assert all(code == 0 for code in statuses.values()), (statuses, group.logs())
