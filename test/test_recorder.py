"""The recorder node on a live graph: MCAP bags both readers decode, nothing lost on stop."""

import signal
import time

from bag_readers import read_both
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
import pytest
from sensor_msgs.msg import JointState

COUNT = 150


def _wait_for_subscriber(publisher, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while publisher.get_subscription_count() == 0:
        assert time.monotonic() < deadline, 'the recorder never subscribed'
        time.sleep(0.1)


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM])
def test_records_every_message_and_finalises_on_signal(tmp_path, stop_signal):
    domain = allocate_domain_id()
    bag = tmp_path / 'bag'
    group = ProcessGroup(domain, tmp_path / 'logs')
    client = GraphClient(domain, 'recorder_test')
    try:
        recorder = group.start('recorder', {
            'output': str(bag), 'discovery_period': 0.2,
            'topics': ['joint_states', 'end_effector_pose', '/diagnostics', 'late_topic']})
        node = client.node
        joints = node.create_publisher(JointState, 'joint_states', 10)
        poses = node.create_publisher(PoseStamped, 'end_effector_pose', 10)
        diagnostics = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        for publisher in (joints, poses, diagnostics):
            _wait_for_subscriber(publisher)
        for i in range(COUNT):
            stamp = node.get_clock().now().to_msg()
            js = JointState(name=['a', 'b'], position=[float(i), -1.0])
            js.header.stamp = stamp
            joints.publish(js)
            ps = PoseStamped()
            ps.header.stamp, ps.header.frame_id, ps.pose.position.x = stamp, 'base', float(i)
            poses.publish(ps)
            if i % 10 == 0:
                diagnostics.publish(DiagnosticArray(status=[DiagnosticStatus(name='x')]))
            time.sleep(0.005)
        # A topic that appears only now is picked up too.
        late = node.create_publisher(JointState, 'late_topic', 10)
        _wait_for_subscriber(late)
        for _ in range(5):
            late.publish(JointState(name=['c'], position=[0.0]))
        time.sleep(1.0)
        recorder.popen.send_signal(stop_signal)
        assert recorder.popen.wait(20) == 0
    finally:
        client.close()
        group.stop_all()
    assert (bag / 'metadata.yaml').is_file()
    counts = read_both(bag)
    assert counts == {'/joint_states': COUNT, '/end_effector_pose': COUNT,
                      '/diagnostics': COUNT // 10, '/late_topic': 5}
    log = recorder.log_path.read_text()
    assert f'/joint_states: {COUNT}' in log


def test_refuses_an_existing_output_directory(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'precious.txt').write_text('keep me')
    group = ProcessGroup(allocate_domain_id(), tmp_path / 'logs')
    recorder = group.start('recorder', {'output': str(bag)})
    try:
        assert recorder.popen.wait(30) != 0
    finally:
        group.stop_all()
    assert 'exists already' in recorder.log_path.read_text()
    assert (bag / 'precious.txt').read_text() == 'keep me'
    assert sorted(p.name for p in bag.iterdir()) == ['precious.txt']
