"""Unit tests of the ROS-edge and calibration modules that need no running node."""

import math
from pathlib import Path

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray, PoseStamped
from kdecomp_ros.calibration.fields import pose_arrays
from kdecomp_ros.calibration.stamp_sync import StampSync
from kdecomp_ros.calibration.validation import check_pose, InvalidMessage, JointMap
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.nodes import evaluator, learner, sim_arm
from kdecomp_ros.ros.conversions import (matrices_from_pose_values, matrices_from_poses,
                                         pose_msgs_from_matrices, pose_stamped, stamp_from_ns,
                                         stamp_ns)
from kdecomp_ros.ros.fk_cdr import FkCdr, restamped
from kdecomp_ros.ros.fk_query import answer_msg, answer_topic, parse_query, query_msg
from kdecomp_ros.ros.params import as_float, as_float_list, as_int_or_list, as_str_list
from kdecomp_ros.ros.pose_cdr import PoseStampedCdr
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
import yaml

REPO = Path(__file__).resolve().parents[1]
ROBOT = load_robot('paper5')


def test_pose_and_stamp_round_trip():
    T = ROBOT.fk(ROBOT.random_configurations(20, np.random.default_rng(0)))
    np.testing.assert_allclose(matrices_from_poses(pose_msgs_from_matrices(T)), T, atol=1e-12)
    # One transform (the scalar path) converts as the same one in a batch does.
    np.testing.assert_allclose(matrices_from_poses(pose_msgs_from_matrices(T[3])), T[3:4],
                               atol=1e-12)
    assert stamp_ns(stamp_from_ns(1_700_000_000_123_456_789)) == 1_700_000_000_123_456_789


def test_joint_map_maps_by_name_and_rejects_bad_states():
    joints = JointMap(['a', 'b', 'c'])
    np.testing.assert_array_equal(joints.positions(['c', 'a', 'b'], [3, 1, 2]), [1, 2, 3])
    cases = {'length_mismatch': (['a', 'b', 'c'], [1, 2]),
             'duplicate_names': (['a', 'a', 'c'], [1, 2, 3]),
             'missing_names': (['a', 'b', 'x'], [1, 2, 3]),
             'no_known_names': (['x', 'y'], [1, 2]),
             'non_finite': (['a', 'b', 'c'], [1, math.nan, 3])}
    for reason, (names, values) in cases.items():
        with pytest.raises(InvalidMessage) as info:
            joints.joint_state(JointState(name=names, position=[float(v) for v in values]))
        assert info.value.reason == reason


def test_joint_map_ignores_other_joints_of_the_driver():
    joints = JointMap(['a', 'b', 'c'])
    # A driver's order, with a gripper finger (NaN: not ours to check) and a second arm.
    names = ['finger', 'c', 'arm2_a', 'a', 'b']
    values = [math.nan, 3.0, 9.0, 1.0, 2.0]
    np.testing.assert_array_equal(joints.select(names, values), [1, 2, 3])
    assert joints.select(['finger', 'arm2_a'], [0.0, 1.0]) is None


def _pose(quat=(0.0, 0.0, 0.0, 1.0), frame='base', x=0.1):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x = x
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quat
    return msg


def test_check_pose():
    np.testing.assert_allclose(check_pose(_pose(), 'base', 1e-3)[:3, 3], [0.1, 0, 0])
    for reason, msg in [('wrong_frame', _pose(frame='world')),
                        ('non_unit_quaternion', _pose(quat=(0, 0, 0, 0))),
                        ('non_unit_quaternion', _pose(quat=(0, 0, 0, 1.1))),
                        ('non_finite', _pose(x=math.nan))]:
        with pytest.raises(InvalidMessage) as info:
            check_pose(msg, 'base', 1e-3)
        assert info.value.reason == reason


def test_sync_pairs_in_either_order_and_refuses_bad_stamps():
    sync = StampSync(tolerance_ns=100, max_future_ns=10 ** 9)
    assert sync.add(0, 1000, 'q1', 0).pair is None
    pair = sync.add(1, 1050, 'T1', 0).pair
    assert (pair.stamp, pair.first, pair.second) == (1000, 'q1', 'T1')
    assert sync.add(1, 2000, 'T2', 0).pair is None          # pose first
    assert sync.add(0, 2000, 'q2', 0).pair.second == 'T2'
    for reason, stamp in [('duplicate_stamp', 2000), ('stamp_out_of_order', 1500),
                          ('future_stamp', 2 * 10 ** 9)]:
        with pytest.raises(InvalidMessage) as info:
            sync.add(0, stamp, 'bad', 0)
        assert info.value.reason == reason
    sync.add(1, 3000, 'lonely pose', 0)
    result = sync.add(0, 4000, 'q4', 0)          # passes the pose: it can never pair now
    assert result.pair is None and result.dropped == [(1, 3000)]


def test_sync_buffers_are_bounded():
    sync = StampSync(0, 10 ** 9, capacity=3)
    dropped = [d for k in range(5) for d in sync.add(0, k, k, 0).dropped]
    assert dropped == [(0, 0), (0, 1)] and sync.pending(0) == 3


def test_fk_query_protocol():
    assert answer_topic('sim_arm/fk_query') == 'sim_arm/fk_answer'
    assert answer_topic('/robot/learner/fk_query') == '/robot/learner/fk_answer'
    assert answer_topic('fk_query') == 'fk_answer'
    q = ROBOT.random_configurations(4, np.random.default_rng(1))
    msg = query_msg(ROBOT.joint_names[::-1], q[:, ::-1], stamp_from_ns(7))
    np.testing.assert_allclose(parse_query(msg, JointMap(ROBOT.joint_names)), q)
    answer = answer_msg(msg, ROBOT.fk(q), 'base')
    assert stamp_ns(answer.header.stamp) == 7 and len(answer.poses) == 4


def test_converters():
    assert as_float(0.0, low_open=True)(200) == 200.0
    assert as_int_or_list()(5) == [5] and as_int_or_list()([5, 4]) == [5, 4]
    assert as_float_list()(None) == []                 # ROS YAML's []
    for convert, value in [(as_float(0.0, low_open=True), 0.0), (as_float(), math.inf),
                           (as_float(), 'x'), (as_float_list([3]), [1.0]),
                           (as_int_or_list(), [0]), (as_str_list(), ['a', 'a'])]:
        with pytest.raises(ValueError):
            convert(value)


@pytest.mark.parametrize('module', [sim_arm, learner, evaluator])
def test_yaml_defaults_match_code(module):
    name = module.__name__.rsplit('.', 1)[-1]
    data = yaml.safe_load((REPO / 'config' / f'{name}.yaml').read_text())
    values = data[name]['ros__parameters']
    assert list(values) == [s.name for s in module.SPECS]
    for spec in module.SPECS:
        assert spec.convert(values[spec.name]) == spec.convert(spec.default), spec.name
        assert spec.description.endswith('.'), spec.name
        Parameter(spec.name, value=spec.default)      # a value rclpy can declare


def test_joint_map_follows_a_driver_whose_names_change():
    # The mapping of the last names is reused while they repeat; any change is mapped anew,
    # and a refused message leaves nothing behind for the next one.
    joints = JointMap(['a', 'b', 'c'])
    stream = [(['a', 'b', 'c'], [1.0, 2.0, 3.0], [1, 2, 3]),
              (['a', 'b', 'c'], [4.0, 5.0, 6.0], [4, 5, 6]),
              (['c', 'b', 'a'], [1.0, 2.0, 3.0], [3, 2, 1]),
              (['finger', 'c', 'b', 'a'], [0.0, 1.0, 2.0, 3.0], [3, 2, 1]),
              (['a', 'a', 'c'], [1.0, 2.0, 3.0], 'duplicate_names'),
              (['a', 'a', 'c'], [1.0, 2.0, 3.0], 'duplicate_names'),
              (['finger'], [0.0], None),
              (['a', 'b', 'c'], [7.0, math.nan, 9.0], 'non_finite'),
              (['a', 'b', 'c'], [7.0, 8.0, 9.0], [7, 8, 9]),
              (['a', 'b', 'c'], [7.0, 8.0], 'length_mismatch'),
              (['a', 'b'], [7.0, 8.0], 'missing_names')]
    for names, values, want in stream:
        if isinstance(want, str):
            with pytest.raises(InvalidMessage) as info:
                joints.select(names, values)
            assert info.value.reason == want
        elif want is None:
            assert joints.select(names, values) is None
        else:
            np.testing.assert_array_equal(joints.select(names, values), want)


def test_check_pose_equals_the_batch_conversion():
    T = ROBOT.fk(ROBOT.random_configurations(20, np.random.default_rng(1)))
    for pose, Ti in zip(pose_msgs_from_matrices(T), T):
        msg = PoseStamped(pose=pose)
        msg.header.frame_id = 'base'
        np.testing.assert_allclose(check_pose(msg, 'base', 1e-3), Ti, atol=1e-14)
        np.testing.assert_allclose(check_pose(msg, 'base', 1e-3),
                                   matrices_from_poses([pose])[0], atol=1e-15)


@pytest.mark.parametrize('frame', ['base', '', 'b', 'base_link', 'world_frame_0', 'bäse'])
def test_pose_cdr_is_what_rclpy_deserialises(frame):
    encoder = PoseStampedCdr(frame)
    assert encoder.verified
    T = ROBOT.fk(ROBOT.random_configurations(5, np.random.default_rng(2)))
    for k, Ti in enumerate(T):
        stamp = 1_700_000_000_000_000_000 + k * 999_999_937
        msg = deserialize_message(encoder.encode(stamp, Ti), PoseStamped)
        assert stamp_ns(msg.header.stamp) == stamp and msg.header.frame_id == frame
        reference = pose_stamped(Ti, stamp, frame).pose
        got, want = (np.array([p.position.x, p.position.y, p.position.z, p.orientation.x,
                               p.orientation.y, p.orientation.z, p.orientation.w])
                     for p in (msg.pose, reference))
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize('frame', ['base', '', 'b', 'world_frame_0', 'bäse'])
def test_fk_query_bytes_read_and_answered_as_the_messages(frame):
    # A test set as the evaluator sends it, names in the driver's order with a gripper.
    cdr = FkCdr(frame)
    assert cdr.verified
    q = ROBOT.random_configurations(1000, np.random.default_rng(3))
    names = ['finger'] + ROBOT.joint_names[::-1]
    rows = np.concatenate([np.zeros((len(q), 1)), q[:, ::-1]], axis=1)
    query = query_msg(names, rows, Time(sec=1_700_000_123, nanosec=987_654_321))
    stamp, read_names, positions = cdr.parse(serialize_message(query))
    joints = JointMap(ROBOT.joint_names)
    assert stamp == (1_700_000_123, 987_654_321) and read_names == names
    np.testing.assert_array_equal(joints.rows(read_names, positions),
                                  parse_query(query, joints))
    T = ROBOT.fk(q)
    fast = deserialize_message(cdr.answer(stamp, T), PoseArray)
    slow = answer_msg(query, T, frame)
    assert fast.header == slow.header and fast.poses == slow.poses


def test_fk_answer_bytes_read_and_the_query_restamped_as_the_messages():
    # The evaluator's side: its test set serialised once and restamped each round, the
    # answers read as doubles, in any frame; unreadable bytes refused as malformed.
    cdr = FkCdr('')
    assert cdr.verified
    q = ROBOT.random_configurations(1000, np.random.default_rng(5))
    data = serialize_message(query_msg(ROBOT.joint_names, q, Time(sec=1, nanosec=2)))
    again = deserialize_message(restamped(data, (1_700_000_456, 999_999_999)), JointTrajectory)
    assert (again.header.stamp.sec, again.header.stamp.nanosec) == (1_700_000_456, 999_999_999)
    assert parse_query(again, JointMap(ROBOT.joint_names)).tolist() == q.tolist()
    T = ROBOT.fk(q)
    for frame in ('world', 'bäse_link'):
        answer = serialize_message(answer_msg(again, T, frame))
        stamp, positions, quaternions = cdr.read_answer(answer)
        assert stamp == 1_700_000_456_999_999_999
        slow = deserialize_message(answer, PoseArray)
        np.testing.assert_array_equal(positions, pose_arrays(slow.poses)[0])
        np.testing.assert_array_equal(quaternions, pose_arrays(slow.poses)[1])
        np.testing.assert_allclose(matrices_from_pose_values(positions, quaternions), T,
                                   atol=1e-12)
    for bad in (answer[:100], answer[:-8], b'\x00\x01'):
        with pytest.raises(InvalidMessage) as refused:
            cdr.read_answer(bad)
        assert refused.value.reason == 'malformed'
    cdr.verified = False                # the message path reads the same
    assert cdr.read_answer(answer)[0] == stamp


def test_joint_map_rows_refuses_what_positions_refuses():
    joints = JointMap(['a', 'b'])
    np.testing.assert_array_equal(joints.rows(['b', 'x', 'a'], [[1.0, 9.0, 2.0]]), [[2.0, 1.0]])
    for names, values, reason in [(['a', 'b'], [[1.0, math.nan]], 'non_finite'),
                                  (['a', 'b'], [[1.0]], 'length_mismatch'),
                                  (['x'], [[1.0]], 'no_known_names'),
                                  (['a'], [[1.0]], 'missing_names')]:
        with pytest.raises(InvalidMessage) as refused:
            joints.rows(names, values)
        assert refused.value.reason == reason


def test_pose_cdr_unverified_builds_the_message():
    encoder = PoseStampedCdr('base')
    encoder.verified = False            # as where the middleware serialises otherwise
    msg = encoder.encode(42, np.eye(4))
    assert isinstance(msg, PoseStamped) and stamp_ns(msg.header.stamp) == 42
