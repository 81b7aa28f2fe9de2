"""
Where the learner's CPU time per message goes: its callbacks fed a driver-rate stream.

Builds the learner node in this process (real rclpy objects, a trained paper5 grid-5
model, mode concurrent, a subscriber on `~/predicted_pose` so that every joint state is
answered) without spinning it, and feeds it a recorded 1 kHz joint_states + 250 Hz tracker
stream as benchmarks/driver_load.py sends it (async stamps, poses 4 ms late), one CDR
message at a time: deserialised as the executor's take does (or as bytes, to a node whose
joint_states subscription is raw), then `_on_joints` /
`_on_pose`.  CPU time (time.process_time: far less stretched by other processes on a shared
machine than wall time) is reported per joint state and per pose, whole, and broken down
by step: each step is wrapped by a meter that adds up its CPU time in context (inclusive;
`other` is the rest of the callback).  Steps missing from the code measured are left out,
so the same script measures an older checkout (PYTHONPATH) for a before / after table.
Then a few joint-state steps each alone in a loop (caches warm: what a step costs without
the learning step and other processes evicting them between two messages), and the
executors' own cost per message: a no-op subscription on a loopback publisher, drained by
SingleThreadedExecutor.spin_once and by EventsExecutor.  Fastest of `--rounds`.
`--profile FILE` writes a cProfile of one round of the stream.

    .venv/bin/python benchmarks/message_path.py [--seconds 2] [--rounds 3] [--profile out]
"""

import argparse
import cProfile
import functools
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Dict, List, Tuple

from driver_load import trajectory
from geometry_msgs.msg import PoseStamped
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.graph.processes import allocate_domain_id
import kdecomp_ros.nodes.learner as learner_module
from kdecomp_ros.nodes.learner import Learner
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import pose_msgs_from_matrices, stamp_from_ns
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

ROBOT = 'paper5'
JOINT_RATE, POSE_RATE, POSE_LAG = 1000.0, 250.0, 0.004
JOINTS, POSES = 'joint state', 'pose'

# (label, stream, where the step lives, its attribute): wrapped by a meter when present.
STEPS = [
    ('drain (take_message: nothing waiting)', JOINTS, 'module', 'drain'),
    ('JointState from its CDR bytes', JOINTS, 'joint_cdr', 'read'),
    ('JointMap.select (names -> node order)', JOINTS, 'joints', 'select'),
    ('check_range', JOINTS, 'session_module', 'check_range'),
    ('pairing.add_joint_state', JOINTS, 'pairing', 'add_joint_state'),
    ('stale tracker (joint state)', JOINTS, 'stale', 'add_joint_state'),
    ('time offset: add_joint_state', JOINTS, 'offset', 'add_joint_state'),
    ('prediction: session.fk (1 configuration)', JOINTS, 'session', 'fk'),
    ('answer: 4x4 -> PoseStamped', JOINTS, 'module', 'pose_stamped'),
    ('answer: 4x4 -> PoseStamped CDR bytes', JOINTS, 'answer', 'encode'),
    ('publish predicted_pose', JOINTS, 'predicted_pub', 'publish'),
    ('check_pose', POSES, 'module', 'check_pose'),
    ('pairing.add_pose', POSES, 'pairing', 'add_pose'),
    ('time offset: add_pose', POSES, 'offset', 'add_pose'),
    ('time offset: add_pair', POSES, 'offset', 'add_pair'),
    ('learn_pair: sample prediction + learning', POSES, 'session', 'learn_pair'),
    ('of which: online learning step (core.online)', POSES, 'online', 'learn'),
]


class Meter:
    """CPU seconds spent inside wrapped callables, by label (inclusive of nested meters)."""

    def __init__(self):
        self.seconds: Dict[str, float] = {}
        self._undo: List[Tuple[object, str, object, bool]] = []

    def wrap(self, owner, attr: str, label: str) -> bool:
        """Wrap owner.attr (a module or an instance); False when it has no such attribute."""
        if not hasattr(owner, attr):
            return False
        original = getattr(owner, attr)
        self.seconds.setdefault(label, 0.0)

        @functools.wraps(original)
        def metered(*args, **kwargs):
            start = time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[label] += time.process_time() - start

        self._undo.append((owner, attr, original, attr in vars(owner)))
        setattr(owner, attr, metered)
        return True

    def unwrap(self) -> None:
        """Restore every wrapped callable."""
        for owner, attr, original, own in reversed(self._undo):
            if own:
                setattr(owner, attr, original)
            else:
                delattr(owner, attr)
        self._undo.clear()


def _stream(robot, seconds: float) -> List[Tuple[bool, bytes]]:
    """Return (is_pose, CDR bytes) in arrival order; stamps lie in the past (never future)."""
    joint_t = np.arange(0.0, seconds, 1.0 / JOINT_RATE)
    pose_t = np.arange(0.5 / POSE_RATE + 0.37 / JOINT_RATE, seconds, 1.0 / POSE_RATE)
    base = time.time_ns() - int((seconds + 5.0) * 1e9)
    events = []
    for t, q in zip(joint_t, trajectory(robot, joint_t).tolist()):
        msg = JointState(name=robot.joint_names, position=q)
        msg.header.stamp = stamp_from_ns(base + int(round(t * 1e9)))
        events.append((t, False, serialize_message(msg)))
    capture = pose_t - POSE_LAG
    for t, pose in zip(capture, pose_msgs_from_matrices(robot.fk(trajectory(robot, capture)))):
        msg = PoseStamped(pose=pose)
        msg.header.frame_id = 'base'
        msg.header.stamp = stamp_from_ns(base + int(round(t * 1e9)))
        events.append((t + POSE_LAG, True, serialize_message(msg)))
    events.sort(key=lambda e: e[0])
    return [(is_pose, raw) for _, is_pose, raw in events]


def _feed(node: Learner, events, seconds: Dict[str, float]) -> None:
    """Deserialise and hand each message to its callback; CPU per stream into `seconds`."""
    for is_pose, raw in events:
        start = time.process_time()
        if is_pose:
            node._on_pose(deserialize_message(raw, PoseStamped))
        else:
            node._on_joints(raw if _takes_bytes(node) else
                            deserialize_message(raw, JointState))
        seconds[POSES if is_pose else JOINTS] += time.process_time() - start


def _takes_bytes(node: Learner) -> bool:
    """Return whether the node's joint_states subscription hands it CDR bytes (raw)."""
    return bool(getattr(node.joint_sub, 'raw', False))


def _owners(node: Learner) -> Dict[str, object]:
    session = node.session
    return {'module': learner_module, 'joints': node.joints,
            'session_module': sys.modules[type(session).__module__], 'session': session,
            'pairing': session.pairing, 'stale': session.stale, 'offset': session.offset,
            'predicted_pub': node.predicted_pub, 'online': session.online,
            'answer': getattr(node, '_answer', None),
            'joint_cdr': getattr(node, '_joint_cdr', None)}


class Bench:
    """A trained model file, the stream, and fresh learner nodes fed with it."""

    def __init__(self, seconds: float):
        robot = load_robot(ROBOT)
        decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5)
        fit_offline(decomp, SimulatedArm(robot))
        self.model = Path(tempfile.mkdtemp(prefix='kdecomp_path_')) / 'model.npz'
        save_model(self.model, decomp)
        self.robot = robot
        self.events = _stream(robot, seconds)
        self.listener = Node('message_path_listener')
        self.listener.create_subscription(PoseStamped, '/learner/predicted_pose',
                                          lambda msg: None, qos.SAMPLE_SUBSCRIPTION)

    def node(self) -> Learner:
        """Return a fresh learner on the model, once it sees the listener."""
        node = Learner(parameter_overrides=[
            Parameter('model_path', value=str(self.model)),
            Parameter('mode', value='concurrent'),
            # The stream's poses are stamped at capture: the offset is given (0), as in
            # throughput.py, so that every pair is learned from the first.
            Parameter('estimate_time_offset', value=False),
            Parameter('robot_description', value=self.robot.description)])
        deadline = time.monotonic() + 10.0
        while node.predicted_pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise RuntimeError('the listener never matched predicted_pose')
            time.sleep(0.05)
        return node

    def counts(self) -> Dict[str, int]:
        """Return the number of joint states and poses of the stream."""
        poses = sum(is_pose for is_pose, _ in self.events)
        return {JOINTS: len(self.events) - poses, POSES: poses}

    def whole(self, rounds: int) -> Tuple[Dict[str, float], dict]:
        """Return the fastest round's CPU seconds per stream, and that node's counters."""
        best, counters = None, {}
        for _ in range(rounds):
            node = self.node()
            self.joint_bytes = _takes_bytes(node)
            seconds = {JOINTS: 0.0, POSES: 0.0}
            _feed(node, self.events, seconds)
            if best is None or sum(seconds.values()) < sum(best.values()):
                s = node.session
                best, counters = seconds, {'answered': s.predictions, 'pairs': s.pairing.pairs,
                                           'learned': s.learned}
            node.destroy_node()
        return best, counters

    def steps(self, rounds: int) -> Dict[str, float]:
        """Return CPU seconds per step (fastest round of each), metered in context."""
        best: Dict[str, float] = {}
        for _ in range(rounds):
            node = self.node()
            owners, meter = _owners(node), Meter()
            for label, _, owner, attr in STEPS:
                meter.wrap(owners[owner], attr, label)
            _feed(node, self.events, {JOINTS: 0.0, POSES: 0.0})
            meter.unwrap()
            for label, value in meter.seconds.items():
                best[label] = min(best.get(label, np.inf), value)
            node.destroy_node()
        return best

    def deserialise(self, rounds: int, joint_bytes: bool) -> Dict[str, float]:
        """
        Return CPU seconds of deserialising the stream, per stream (fastest round).

        `joint_bytes`: the node takes joint states as CDR bytes, none are deserialised.
        """
        best = {JOINTS: 0.0 if joint_bytes else np.inf, POSES: np.inf}
        streams = [(POSES, PoseStamped)] + ([] if joint_bytes else [(JOINTS, JointState)])
        for _ in range(rounds):
            for stream, kind in streams:
                raws = [raw for is_pose, raw in self.events if is_pose == (stream == POSES)]
                start = time.process_time()
                for raw in raws:
                    deserialize_message(raw, kind)
                best[stream] = min(best[stream], time.process_time() - start)
        return best

    def profile(self, path: str) -> None:
        """Write a cProfile of one round of the stream to `path`."""
        node = self.node()
        seconds = {JOINTS: 0.0, POSES: 0.0}
        cProfile.runctx('_feed(node, events, seconds)', globals(),
                        {'node': node, 'events': self.events, 'seconds': seconds}, path)
        node.destroy_node()


def hot_steps(bench: Bench, rounds: int) -> List[tuple]:
    """Return (step, CPU us) of the joint-state steps each alone in a loop (caches warm)."""
    node = bench.node()
    session = node.session
    raws = [raw for is_pose, raw in bench.events if not is_pose]
    if _takes_bytes(node):
        msgs = raws
        read = node._joint_cdr.read
        select = ('read CDR bytes + JointMap.select',
                  lambda i: node.joints.select(*read(raws[i])[1:]))
    else:
        msgs = [deserialize_message(raw, JointState) for raw in raws]
        select = ('JointMap.select',
                  lambda i: node.joints.select(msgs[i].name, msgs[i].position))
    qs = [select[1](i) for i in range(len(msgs))]
    T = session.fk(qs[0][None])[0]
    answer = getattr(node, '_answer', None)
    steps = [('drain', lambda i: learner_module.drain(node.joint_sub, msgs[i])), select,
             ('prediction: session.fk', lambda i: session.fk(qs[i][None])),
             ('publish predicted_pose', lambda i: node._publish_pose(node.predicted_pub, i, T))]
    if answer is not None:
        steps.append(('answer: CDR bytes', lambda i: answer.encode(i, T)))
    rows = []
    for label, step in steps:
        best = np.inf
        for _ in range(rounds):
            start = time.process_time()
            for i in range(len(msgs)):
                step(i)
            best = min(best, (time.process_time() - start) / len(msgs))
        rows.append((f'hot loop: {label}', 1e6 * best))
    node.destroy_node()
    return rows


def executor_cost(count: int) -> List[tuple]:
    """Return the executors' CPU us per message of a no-op JointState subscription."""
    rows = []
    for label, make in (('SingleThreadedExecutor.spin_once', SingleThreadedExecutor),
                        ('EventsExecutor', EventsExecutor)):
        node = Node('executor_cost')
        received = []
        node.create_subscription(JointState, 'cost', received.append, qos.SAMPLES)
        pub = node.create_publisher(JointState, 'cost', qos.SAMPLES)
        executor = make()
        executor.add_node(node)
        msg = JointState(name=['a'] * 5, position=[0.0] * 5)
        seconds = []
        for _ in range(3):
            received.clear()
            batch = 150                 # below the SAMPLES depth: nothing is dropped
            total = 0.0
            while len(received) < count:
                for _ in range(batch):
                    pub.publish(msg)
                time.sleep(0.02)        # delivered into the reader's history
                start = time.process_time()
                want = min(count, len(received) + batch)
                while len(received) < want:
                    executor.spin_once(timeout_sec=0.1)
                total += time.process_time() - start
            seconds.append(total / len(received) * 1e6)
        rows.append((f'{label}: take + dispatch, no-op callback', float(np.min(seconds))))
        executor.shutdown()
        node.destroy_node()
    return rows


def _print(bench: Bench, rounds: int) -> None:
    counts = bench.counts()
    whole, counters = bench.whole(rounds)
    steps = bench.steps(rounds)
    wire = bench.deserialise(rounds, bench.joint_bytes)
    print(f'stream: {counts[JOINTS]} joint states, {counts[POSES]} poses; fastest whole round: '
          f'{counters}')
    print('| step | per | CPU us |\n|---|---|---:|')
    for stream, kind in ((JOINTS, 'JointState'), (POSES, 'PoseStamped')):
        n = counts[stream]
        if stream == JOINTS and bench.joint_bytes:
            print(f'| deserialise {kind} (CDR -> Python) | {stream} | - (read as bytes) |')
        else:
            print(f'| deserialise {kind} (CDR -> Python) | {stream} | '
                  f'{1e6 * wire[stream] / n:.1f} |')
        for label, each, _, _ in STEPS:
            if each == stream and label in steps:
                print(f'| {label} | {stream} | {1e6 * steps[label] / n:.1f} |')
        # Top-level steps only (learn_pair contains online.learn): the rest is `other`.
        inside = sum(steps[label] for label, each, _, _ in STEPS
                     if each == stream and label in steps and not label.startswith('of which'))
        callback = whole[stream] - wire[stream]
        print(f'| other (callback glue, counters, clock) | {stream} | '
              f'{1e6 * max(callback - inside, 0.0) / n:.1f} |')
        print(f'| **whole: deserialise + callback** | {stream} | '
              f'**{1e6 * whole[stream] / n:.1f}** |')
    seconds = counts[JOINTS] / JOINT_RATE
    print(f'| **whole stream, % of a core at {JOINT_RATE:.0f} Hz + {POSE_RATE:.0f} Hz** | | '
          f'**{100 * sum(whole.values()) / seconds:.1f} %** |')


def main() -> int:
    """Print the breakdown as a Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=2.0, help='of the recorded stream')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--executor-messages', type=int, default=3000)
    parser.add_argument('--profile', default='', help='cProfile output of one round')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(domain_id=allocate_domain_id())    # its own graph: loopback traffic only
    try:
        bench = Bench(args.seconds)
        _print(bench, args.rounds)
        if args.profile:
            bench.profile(args.profile)
        for step, us in hot_steps(bench, args.rounds) + executor_cost(args.executor_messages):
            print(f'| {step} | message | {us:.1f} |')
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
