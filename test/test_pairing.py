"""Pairing by time of a joint_states stream with a late, slower or faster pose stream."""

from kdecomp_ros.calibration.pairing import pair_recorded, PairingConfig, TimePairing
from kdecomp_ros.calibration.validation import InvalidMessage
import numpy as np
import pytest

MS = 1_000_000
S = 1_000_000_000
T0 = 1_700_000_000 * S          # a wall-clock-like epoch
VELOCITY = np.array([0.8, -0.5, 0.3])     # rad/s: linear motion, interpolated exactly
STRAY = np.array([1.5, 1.5, 1.5])         # a second source's fixed configuration


def true_q(stamp_ns):
    """Return the joints of the test motion at a stamp (linear in time)."""
    return 0.1 + VELOCITY * ((stamp_ns - T0) / S)


def pose_of(stamp_ns):
    """Return a pose that encodes its capture time, to check what it was paired with."""
    T = np.eye(4)
    T[0, 3] = (stamp_ns - T0) / S
    return T


def streams(joint_hz, pose_hz, seconds, delay_ns=0, offset_ns=0):
    """
    Return the messages of a driver and a tracker in arrival order.

    Poses are captured at t, stamped t + offset_ns and arrive delay_ns after capture.
    """
    events = []
    for k in range(int(seconds * joint_hz)):
        stamp = T0 + round(k * S / joint_hz)
        events.append((stamp, 0, stamp, true_q(stamp)))
    for k in range(int(seconds * pose_hz)):
        capture = T0 + round(k * S / pose_hz) + 3 * MS
        events.append((capture + delay_ns, 1, capture + offset_ns, pose_of(capture)))
    return sorted(events, key=lambda e: (e[0], e[1]))


def run(pairing, events):
    """Feed the events; return the pairs in the order they came out (refusals are counted)."""
    pairs = []
    for arrival, stream, stamp, item in events:
        try:
            if stream == 0:
                pairs += pairing.add_joint_state(stamp, item, arrival)
            else:
                pairs += pairing.add_pose(stamp, item, arrival)
        except InvalidMessage:
            continue
    return pairs


@pytest.mark.parametrize('joint_hz, pose_hz', [(10, 500), (1000, 10), (500, 120), (30, 360),
                                               (1000, 500)])
def test_every_pose_gets_the_joints_of_its_capture_time(joint_hz, pose_hz):
    offset = 8 * MS
    pairing = TimePairing(PairingConfig(time_offset=offset / S))
    events = streams(joint_hz, pose_hz, 3.0, delay_ns=15 * MS, offset_ns=offset)
    pairs = run(pairing, events)
    poses = sum(1 for e in events if e[1] == 1)
    # The poses captured after the last joint state still wait; all others are paired.
    last_joint = max(e[2] for e in events if e[1] == 0)
    waiting = sum(1 for e in events if e[1] == 1 and e[2] - offset > last_joint)
    assert len(pairs) == poses - waiting and pairing.pending == waiting
    assert not pairing.dropped and not pairing.refused
    for pair in pairs:
        capture = T0 + round(pair.T[0, 3] * S)
        assert pair.joint_stamp == capture
        np.testing.assert_allclose(pair.q, true_q(capture), atol=1e-9)


def test_a_gap_in_joint_states_drops_the_poses_inside_it():
    pairing = TimePairing(PairingConfig(max_joint_state_gap=0.2))
    events = [e for e in streams(100, 50, 2.0)
              if not (e[1] == 0 and T0 + 700 * MS < e[2] < T0 + 1000 * MS)]
    pairs = run(pairing, events)
    inside = [e for e in events if e[1] == 1 and T0 + 690 * MS < e[2] < T0 + 1000 * MS]
    assert pairing.dropped['joint_state_gap'] == len(inside) > 0
    assert all(not T0 + 690 * MS < p.stamp < T0 + 1000 * MS for p in pairs)


def test_a_pose_never_bracketed_is_dropped_after_the_timeout():
    pairing = TimePairing(PairingConfig(pair_timeout=0.5))
    pairing.add_joint_state(T0, true_q(T0), T0)
    assert pairing.add_pose(T0 + 10 * MS, pose_of(T0), T0 + 10 * MS) == []
    pairing.expire(T0 + 400 * MS)
    assert pairing.pending == 1
    pairing.expire(T0 + 600 * MS)
    assert pairing.pending == 0 and pairing.dropped['pair_timeout'] == 1


def test_a_pose_older_than_the_buffer_is_dropped():
    pairing = TimePairing(PairingConfig(buffer=1.0))
    for k in range(300):
        stamp = T0 + k * 10 * MS
        pairing.add_joint_state(stamp, true_q(stamp), stamp)
    assert pairing.add_pose(T0 + 500 * MS, pose_of(T0), T0 + 3 * S) == []
    assert pairing.dropped['before_joint_states'] == 1
    assert len(pairing.add_pose(T0 + 2500 * MS, pose_of(T0), T0 + 3 * S)) == 1


def test_stamp_rules_refuse_and_change_nothing():
    pairing = TimePairing(PairingConfig(max_future=1.0))
    pairing.add_joint_state(T0, true_q(T0), T0)
    pairing.add_pose(T0 + 5 * MS, pose_of(T0), T0)
    cases = [(0, T0, 'duplicate_stamp'), (0, T0 - MS, 'stamp_out_of_order'),
             (0, T0 + 2 * S, 'future_stamp'), (1, T0 + 5 * MS, 'duplicate_stamp'),
             (1, T0 + 4 * MS, 'stamp_out_of_order'), (1, T0 + 2 * S, 'future_stamp')]
    for stream, stamp, reason in cases:
        with pytest.raises(InvalidMessage) as info:
            if stream == 0:
                pairing.add_joint_state(stamp, true_q(stamp), T0)
            else:
                pairing.add_pose(stamp, pose_of(stamp), T0)
        assert info.value.reason == reason
    assert sum(pairing.refused.values()) == len(cases)
    pairs = pairing.add_joint_state(T0 + 10 * MS, true_q(T0 + 10 * MS), T0 + 10 * MS)
    assert [p.stamp for p in pairs] == [T0 + 5 * MS]


def test_a_clock_jump_starts_a_new_epoch_and_nothing_straddles_it():
    pairing = TimePairing(PairingConfig(jump=1.0))
    for k in range(10):
        stamp = T0 + k * 10 * MS
        pairing.add_joint_state(stamp, true_q(stamp), stamp)
    pairing.add_pose(T0 + 200 * MS, pose_of(T0), T0)        # waits for a later joint state
    restart = T0 - 100 * S                                   # the joints' clock restarted
    assert pairing.add_joint_state(restart, true_q(restart), T0) == []
    assert pairing.jumps == 1 and pairing.dropped['clock_jump'] == 1
    # An old-epoch pose that a new-epoch joint state would bracket is never paired.
    assert pairing.add_pose(T0 + 300 * MS, pose_of(T0), T0) == []
    assert pairing.add_joint_state(restart + 10 * MS, true_q(restart), T0) == []
    assert pairing.pending == 0
    # Once the tracker's clock restarts too, pairs resume in the new epoch.
    pairing.add_pose(restart + 15 * MS, pose_of(restart), T0)
    pairs = pairing.add_joint_state(restart + 20 * MS, true_q(restart), T0)
    assert [p.stamp for p in pairs] == [restart + 15 * MS] and pairing.jumps == 2


def test_a_second_source_on_joint_states_is_refused_and_never_interpolated():
    pairing = TimePairing(PairingConfig(max_joint_speed=10.0))
    events = streams(500, 120, 4.0) + stray_states(T0 + MS, 100, 4.0)
    events.sort(key=lambda e: (e[0], e[1]))
    pairs = run(pairing, events)
    assert pairing.refused['joint_speed'] == 400
    assert len(pairs) > 450
    assert_paired_with_the_robot(pairs)
    assert pairing.second_source == 100              # the stray's states in the last 1 s
    alone = TimePairing()
    run(alone, streams(500, 120, 1.0))
    assert alone.second_source == 0


def stray_states(start_ns, hz, seconds, q=STRAY):
    """Return a stray publisher's states at one fixed configuration, stamped on arrival."""
    return [(start_ns + round(k * S / hz), 0, start_ns + round(k * S / hz), q)
            for k in range(int(seconds * hz))]


def assert_paired_with_the_robot(pairs):
    """Check that every pair holds the robot's joints at its capture time, not a stray's."""
    for pair in pairs:
        np.testing.assert_allclose(pair.q, true_q(pair.joint_stamp), atol=1e-9)


def run_stalled(stall_ms, stray_from_ms):
    """
    Pair a driver (500 Hz) and tracker (120 Hz) that stall at 2 s with a 100 Hz stray.

    For stall_ms nothing of the driver and tracker arrives; then their messages of the stall
    come in one burst, with their own stamps.  The stray publishes on time from
    stray_from_ms until the end (4 s).  Return the pairing and its pairs.
    """
    stall, end = T0 + 2 * S, T0 + 2 * S + stall_ms * MS
    events = [(max(arrival, end) if stall <= arrival < end else arrival, stream, stamp, item)
              for arrival, stream, stamp, item in streams(500, 120, 4.0, delay_ns=8 * MS)]
    events += stray_states(T0 + stray_from_ms * MS, 100, 4.0 - stray_from_ms / 1000)
    events.sort(key=lambda e: (e[0], e[1]))
    pairing = TimePairing(PairingConfig(max_joint_state_gap=0.2))
    return pairing, run(pairing, events)


@pytest.mark.parametrize('stall_ms', [60, 400])
def test_a_stalled_driver_does_not_hand_the_stream_to_a_stray_source(stall_ms):
    # A loaded machine: the driver (and its tracker) publish nothing for stall_ms, then the
    # states and poses of the stall arrive in one burst with their own stamps, while a
    # stray publisher keeps publishing on time.  A run of refused stray states is not a
    # moved stream: the denser source stays the robot.
    pairing, pairs = run_stalled(stall_ms, stray_from_ms=501)
    assert pairing.resyncs == 0
    assert len(pairs) > 0.95 * 120 * 4.0
    assert_paired_with_the_robot(pairs)


def test_a_stray_state_first_after_a_gap_is_never_paired():
    # The driver drops out for 0.5 s; a stray publisher (10 Hz, like joint_state_publisher)
    # starts inside the gap, so its states begin the stream's new segments (each its own:
    # 100 ms apart is a stall of a 500 Hz stream).  No pose is interpolated up to a
    # segment's first state, the driver's states go on as a segment of their own, and the
    # stray is never paired.
    events = [e for e in streams(500, 120, 3.0, delay_ns=8 * MS)
              if not (e[1] == 0 and T0 + S < e[2] < T0 + 1500 * MS)]
    events += stray_states(T0 + 1251 * MS, 10, 1.7)
    events.sort(key=lambda e: (e[0], e[1]))
    pairing = TimePairing(PairingConfig(max_joint_state_gap=0.2, resync_states=5))
    pairs = run(pairing, events)
    assert pairing.dropped['joint_state_gap'] > 0
    assert any(p.stamp > T0 + 1500 * MS for p in pairs)
    assert_paired_with_the_robot(pairs)


def test_a_stray_that_begins_a_segment_in_a_stall_gives_way_to_the_catch_up():
    # The driver and its tracker stall for 0.5 s, then their states and poses arrive in a
    # burst with their own stamps; a 100 Hz stray source starts inside the stall, on time,
    # and its states are a new segment long enough to be trusted.  The burst's first state
    # continues the stream from before the stall: the stray's segment is demoted.
    pairing, pairs = run_stalled(500, stray_from_ms=2251)
    assert pairing.resyncs == 1
    assert len(pairs) > 0.95 * 120 * 4.0
    assert_paired_with_the_robot(pairs)


def test_a_stray_within_reach_does_not_continue_a_stalled_stream():
    # The driver's process pauses for 120 ms (nothing stamped in it) while its tracker and
    # a 100 Hz stray publish on.  The stray's configuration is 0.5 rad from the robot's:
    # within the speed bound over 120 ms (10 rad/s), far beyond it over one 2 ms period.
    stall = T0 + 2 * S
    events = [e for e in streams(500, 120, 3.0, delay_ns=8 * MS)
              if not (e[1] == 0 and stall < e[2] < stall + 120 * MS)]
    events += stray_states(T0 + 501 * MS, 100, 2.4, q=true_q(stall) + 0.5)
    events.sort(key=lambda e: (e[0], e[1]))
    pairing = TimePairing(PairingConfig(max_joint_state_gap=0.2, max_joint_speed=10.0))
    pairs = run(pairing, events)
    assert len(pairs) > 0.9 * 120 * 3.0
    assert_paired_with_the_robot(pairs)


def test_a_jump_of_the_stream_itself_is_not_a_second_source():
    # An encoder re-zeroed while streaming: every state from 1.5 s on reads 0.17 rad more.
    # The states right after the jump are refused until the implied speed is plausible
    # again; nothing else publishes, so no second source is reported.
    events = [(a, stream, stamp, item + 0.17 if stream == 0 and stamp >= T0 + 1500 * MS
               else item) for a, stream, stamp, item in streams(500, 120, 3.0)]
    pairing = TimePairing(PairingConfig(max_joint_speed=10.0))
    reported = []
    for event in events:
        run(pairing, [event])
        reported.append(pairing.second_source)
    assert pairing.refused['joint_speed'] >= 5 and max(reported) == 0


def test_per_joint_speed_limits_apply():
    pairing = TimePairing(PairingConfig(max_joint_speed=[1.0, 1.0, 0.1]))
    pairing.add_joint_state(T0, np.zeros(3), T0)
    pairing.add_joint_state(T0 + 10 * MS, [0.009, 0.0, 0.0], T0 + 10 * MS)
    with pytest.raises(InvalidMessage) as info:
        pairing.add_joint_state(T0 + 20 * MS, [0.009, 0.0, 0.002], T0 + 20 * MS)
    assert info.value.reason == 'joint_speed'


def test_a_stray_first_state_gives_way_to_the_real_stream():
    pairing = TimePairing(PairingConfig(resync_states=5))
    pairing.add_joint_state(T0, np.array([1.5, 1.5, 1.5]), T0)
    refused = 0
    for k in range(1, 20):
        stamp = T0 + k * 2 * MS
        try:
            pairing.add_joint_state(stamp, true_q(stamp), stamp)
        except InvalidMessage:
            refused += 1
    assert refused == 4 and pairing.resyncs == 1
    pairs = pairing.add_pose(T0 + 15 * MS, pose_of(T0), T0 + 40 * MS)
    np.testing.assert_allclose(pairs[0].q, true_q(T0 + 15 * MS), atol=1e-9)


@pytest.mark.parametrize('skew_s', [-5.0, 3.0])
def test_a_tracker_clock_seconds_off_is_named(skew_s):
    pairing = TimePairing(PairingConfig(max_future=10.0))
    events = streams(100, 50, 3.0, offset_ns=round(skew_s * S))
    pairs = run(pairing, events)
    assert pairs == [] and pairing.clock_mismatch == pytest.approx(skew_s, abs=0.05)
    healthy = TimePairing()
    run(healthy, streams(100, 50, 3.0, offset_ns=20 * MS))
    assert healthy.clock_mismatch is None


def test_recorded_streams_are_paired_offline():
    events = streams(200, 60, 2.0, offset_ns=8 * MS)
    joints = [e for e in events if e[1] == 0]
    poses = [e for e in events if e[1] == 1][::-1]           # order does not matter
    pairs, pairing = pair_recorded([e[2] for e in joints], np.array([e[3] for e in joints]),
                                   [e[2] for e in poses], np.array([e[3] for e in poses]),
                                   PairingConfig(time_offset=0.008))
    assert len(pairs) == len(poses) - pairing.pending
    for pair in pairs:
        np.testing.assert_allclose(pair.q, true_q(pair.joint_stamp), atol=1e-9)


@pytest.mark.parametrize('field, value', [('max_joint_state_gap', 0.0), ('pair_timeout', -1.0),
                                          ('jump', -1.0), ('max_joint_speed', [1.0, 0.0]),
                                          ('resync_states', 0)])
def test_bad_configuration_is_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        PairingConfig(**{field: value})
