"""
What rclpy 7.1.6's executors can do for the learner: coroutine services and draining.

Three questions, answered by running them (prints one line per finding):
1. Does a coroutine (async) service callback that awaits a worker thread's Future (the
   learner's `~/start_offline_phase`) get its response out under EventsExecutor, and do
   subscription callbacks keep running while it awaits?  Same under the
   SingleThreadedExecutor, for reference.
2. Can a subscription callback drain the messages still waiting in its reader (take them
   all and handle them as one batch) with `subscription.handle.take_message`, under
   either executor, without the executor tripping over the messages it was told about?
3. Can a timer drain a subscription the executor never takes from (messages queue in its
   reader until the timer takes them all)?

    .venv/bin/python benchmarks/executor_probe.py
"""

import os
import sys
import threading
import time
import traceback

from kdecomp_ros.graph.processes import allocate_domain_id
from kdecomp_ros.ros import qos
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

EXECUTORS = {'SingleThreadedExecutor': SingleThreadedExecutor,
             'EventsExecutor': EventsExecutor}


def _spin_for(executor, seconds: float, until=lambda: False) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not until():
        executor.spin_once(timeout_sec=0.05)


def coroutine_service(make_executor) -> str:
    """Call an async service that awaits a worker thread while samples keep arriving."""
    server = Node('probe_server')
    samples = []
    server.create_subscription(JointState, 'probe_samples', samples.append, qos.SAMPLES)

    async def on_trigger(request, response):
        done = Future()

        def work():
            time.sleep(0.5)             # the offline phase's worker, waiting for samples
            done.set_result(len(samples))
        threading.Thread(target=work, daemon=True).start()
        seen_before = len(samples)
        seen_after = await done
        response.success = True
        response.message = f'{seen_after - seen_before} samples arrived while awaiting'
        return response

    server.create_service(Trigger, 'probe_trigger', on_trigger,
                          callback_group=ReentrantCallbackGroup())
    client_node = Node('probe_client')
    pub = client_node.create_publisher(JointState, 'probe_samples', qos.SAMPLES)
    client = client_node.create_client(Trigger, 'probe_trigger')
    executor = make_executor()
    executor.add_node(server)
    executor.add_node(client_node)
    _spin_for(executor, 5.0, client.service_is_ready)
    future = client.call_async(Trigger.Request())
    deadline = time.monotonic() + 5.0
    try:
        while time.monotonic() < deadline and not future.done():
            pub.publish(JointState(name=['a'], position=[0.0]))
            executor.spin_once(timeout_sec=0.01)
        result = (f'response: {future.result().message}' if future.done()
                  else 'NO response within 5 s')
    except Exception as exc:   # noqa: B902 - the finding is whatever it raises
        result = (f'spin_once raised {type(exc).__name__} {exc} from '
                  f'{traceback.extract_tb(exc.__traceback__)[-1].name}(): the coroutine '
                  'was handed to send_response, never run')
    executor.shutdown()
    server.destroy_node()
    client_node.destroy_node()
    return result


def callback_drain(make_executor) -> str:
    """Publish a burst; the first callback takes what else is waiting with take_message."""
    node = Node('probe_drain')
    batches = []

    def on_joints(msg):
        batch = [msg]
        while True:
            taken = subscription.handle.take_message(JointState, False)
            if taken is None:
                break
            batch.append(taken[0])
        batches.append(len(batch))

    subscription = node.create_subscription(JointState, 'probe_burst', on_joints, qos.SAMPLES)
    pub = node.create_publisher(JointState, 'probe_burst', qos.SAMPLES)
    executor = make_executor()
    executor.add_node(node)
    _spin_for(executor, 0.5)
    for i in range(100):
        pub.publish(JointState(name=['a'], position=[float(i)]))
    time.sleep(0.2)
    try:
        _spin_for(executor, 1.0)
        result = (f'100 published -> {sum(batches)} received in {len(batches)} callbacks, '
                  f'largest batch {max(batches, default=0)}')
    except Exception as exc:   # noqa: B902 - the finding is whatever it raises
        result = f'raised {type(exc).__name__}: {exc}'
    executor.shutdown()
    node.destroy_node()
    return result


def timer_drain(make_executor) -> str:
    """Drain a subscription the executor never takes from with a 20 Hz timer."""
    node = Node('probe_timer_drain')
    holder = Node('probe_holder')          # never added to an executor
    subscription = holder.create_subscription(JointState, 'probe_timer', lambda m: None,
                                              qos.SAMPLES)
    batches = []

    def drain():
        count = 0
        while subscription.handle.take_message(JointState, False) is not None:
            count += 1
        if count:
            batches.append(count)

    node.create_timer(0.05, drain)
    pub = node.create_publisher(JointState, 'probe_timer', qos.SAMPLES)
    executor = make_executor()
    executor.add_node(node)
    _spin_for(executor, 0.5)
    for i in range(100):
        pub.publish(JointState(name=['a'], position=[float(i)]))
    _spin_for(executor, 0.5)
    result = (f'100 published -> {sum(batches)} taken by the timer in {len(batches)} '
              f'drains')
    executor.shutdown()
    node.destroy_node()
    holder.destroy_node()
    return result


def main() -> int:
    """Run every probe under both executors and print the findings."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(domain_id=allocate_domain_id())    # its own graph: loopback traffic only
    try:
        for probe in (coroutine_service, callback_drain, timer_drain):
            for name, make in EXECUTORS.items():
                print(f'{probe.__name__} under {name}: {probe(make)}', flush=True)
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
