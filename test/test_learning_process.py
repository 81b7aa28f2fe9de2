"""Online learning in a worker process: the same model, and a caller that never waits."""

import os
import signal

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.channel import Channel, channel_pair
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.learning_process import LearningProcess
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest
from threadpoolctl import threadpool_limits

ROBOT = load_robot('paper5')
SHIFTED = ROBOT.with_encoder_offset(np.radians(5.0))


def _trained():
    decomp = make_decomposition('psom', ROBOT.joint_names, ROBOT.lower, ROBOT.upper, '3')
    fit_offline(decomp, SimulatedArm(ROBOT))
    return decomp


def _stream(n, seed=0):
    q, _ = motion_stream(Motion('trajectory'), ROBOT, n, np.random.default_rng(seed))
    return q, SHIFTED.fk(q)


@pytest.fixture
def process():
    learning = LearningProcess(_trained(), backlog=400)
    learning.wait()                     # started: the first report of its model came back
    yield learning
    learning.close()


@pytest.mark.parametrize('mode', ['concurrent', 'n2_only'])
def test_the_worker_learns_exactly_what_a_learner_in_the_caller_learns(process, mode):
    q, T = _stream(300)
    here = OnlineLearner(_trained())
    with threadpool_limits(1, user_api='blas'):      # as in the worker: the same sums
        learned_here = sum(here.learn(q[k], T[k], mode) for k in range(len(q)))
    for k in range(len(q)):
        process.learn(q[k], T[k], mode)
        if k % 100 == 99:
            process.wait()
    assert (process.learned, process.refused, process.dropped) == (
        learned_here, len(q) - learned_here, 0)
    assert process.counters == here.counters
    assert here.counters['shifts'] == 1                 # the encoder shift was learned
    for a, b in zip(process.decomp.chains, here.decomp.chains):
        np.testing.assert_allclose(a.weights, b.weights, rtol=0, atol=1e-12)
    assert max(np.abs(a.weights - b.weights).max()
               for a, b in zip(process.decomp.chains, _trained().chains)) > 1e-3


def test_the_worker_learns_with_the_velocity_and_moves_its_lag_with_the_pairing(process):
    # As the session sends them: each pair with the joints' velocity, and a retime when
    # its time offset estimate moves the pairing.
    q, T = _stream(300)
    velocity = np.gradient(q, 1.0 / 117.0, axis=0)
    here = OnlineLearner(_trained())
    with threadpool_limits(1, user_api='blas'):
        for k in range(len(q)):
            here.learn(q[k], T[k], 'concurrent', velocity=velocity[k])
        here.retime(0.002)
    for k in range(len(q)):
        process.learn(q[k], T[k], 'concurrent', velocity=velocity[k])
        if k % 100 == 99:
            process.wait()
    process.retime(0.002)
    process.learn(q[-1], T[-1], 'frozen')       # a report after the retime
    process.wait()
    assert process.counters == here.counters
    assert here.counters['residual_lag_ms'] != 0.0


def test_a_stopped_worker_never_holds_the_caller_and_what_it_misses_is_counted():
    learning = LearningProcess(_trained(), backlog=10)
    try:
        learning.wait()
        q, T = _stream(300)
        os.kill(learning._worker.process.pid, signal.SIGSTOP)
        try:
            for k in range(len(q)):                     # would hang if a send waited
                learning.learn(q[k], T[k], 'concurrent')
            assert learning.dropped == 300 - 128        # _IN_FLIGHT unread, then dropped
        finally:
            os.kill(learning._worker.process.pid, signal.SIGCONT)
        learning.wait()
        # The worker read what was in flight at once and kept the newest 10 (its backlog).
        assert learning.learned + learning.refused + learning.dropped == 300
        assert 10 <= learning.learned + learning.refused < 128
    finally:
        learning.close()


def test_pairs_sent_for_a_replaced_model_never_reach_the_new_one(process):
    q, T = _stream(200)
    for k in range(len(q)):
        process.learn(q[k], T[k], 'concurrent')
    fresh = _trained()
    process.reset(fresh)
    process.wait()
    assert process.learned + process.refused + process.dropped == 200
    for a, b in zip(fresh.chains, _trained().chains):
        np.testing.assert_array_equal(a.weights, b.weights)
    q, T = _stream(50, seed=1)
    for k in range(len(q)):
        process.learn(q[k], T[k], 'concurrent')
    process.wait()
    assert max(np.abs(a.weights - b.weights).max()
               for a, b in zip(fresh.chains, _trained().chains)) > 0


def test_an_error_in_the_worker_is_raised_in_the_caller(process):
    process.learn(np.zeros(3), np.eye(4), 'concurrent')     # paper5 has 5 joints
    with pytest.raises(RuntimeError, match='learn needs q'):
        process.wait()


def test_a_channel_returns_only_complete_messages_and_keeps_what_the_socket_refuses():
    ours, sock = channel_pair()
    theirs = Channel(sock)
    big = np.arange(200_000.0)                  # 1.6 MB: many times the socket's buffer
    ours.post(('big', big))
    ours.post('after')
    assert ours._outgoing                       # posting did not wait: the rest is kept
    assert theirs.receive() == []               # a part has arrived, no whole message
    received = []
    for _ in range(10_000):
        ours.flush()
        received += theirs.receive()
        if len(received) == 2:
            break
    assert received[0][0] == 'big' and received[1] == 'after'
    np.testing.assert_array_equal(received[0][1], big)
    ours.close()
    assert theirs.wait(5.0)                     # the end of the stream is readable
    with pytest.raises(EOFError):
        theirs.receive()
