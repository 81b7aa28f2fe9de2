"""
`robot_description` on the graph: sim_arm publishes it, the learner and evaluator follow it.

As robot_state_publisher does on a real robot, the description (URDF text) is a
std_msgs/String on the relative topic `robot_description` (it follows the robot's
namespace), transient local (qos.DESCRIPTION), so a node started later still gets it.  A
learner or evaluator takes its robot from its `robot_description` parameter when that is
set, else from the topic, waiting for it as long as it takes (a log line every
`WAIT_LOG_PERIOD` s).  What is accepted or refused is decided by the ROS-free
calibration.description.DescriptionGate: a bad first description raises RobotFileError
(from a subscription callback it ends the spin: ros/spin.run_node exits 1 with one line), a
different later one is refused with a WARN.
"""

from typing import Any, Callable, Mapping, Optional

from rclpy.clock import Clock, ClockType
from std_msgs.msg import String

from . import qos
from .. import contract
from ..calibration.description import CalibrationChain, DescriptionGate

__all__ = ['DescriptionFollower', 'WAIT_LOG_PERIOD', 'publish_description']

WAIT_LOG_PERIOD = 5.0       # s between "waiting for the robot description" lines


def publish_description(node, text: str):
    """Publish `text` once on robot_description (latched: transient local); return the pub."""
    publisher = node.create_publisher(String, contract.ROBOT_DESCRIPTION, qos.DESCRIPTION)
    publisher.publish(String(data=text))
    return publisher


class DescriptionFollower:
    """Hands a node its CalibrationChain once the robot description is known."""

    def __init__(self, node, params: Mapping[str, Any], learner: Optional[str],
                 on_chain: Callable[[CalibrationChain], None]):
        """
        Follow the description for `node` (params: joint_specs of ros/stream_params).

        `learner` is the learner type the chain must suit (None: no learner, the
        evaluator); `on_chain` is called once, with the chain, when the description is
        known: from here when the parameter holds it, else from the subscription.
        """
        self._node, self._on_chain = node, on_chain
        self._log = node.get_logger()
        self.gate = DescriptionGate(params['base_link'], params['tip_link'],
                                    params['joint_names'], params['joint_lower'],
                                    params['joint_upper'], learner, warn=self._log.warning)
        self.topic = node.resolve_topic_name(contract.ROBOT_DESCRIPTION)
        self._timer = None
        # Subscribed also when the parameter decides: a different robot on the topic warns.
        node.create_subscription(String, contract.ROBOT_DESCRIPTION,
                                 lambda msg: self._take(msg.data, self.topic), qos.DESCRIPTION)
        if params['robot_description']:
            self._take(params['robot_description'], 'parameter robot_description')
            return
        # A steady clock: under use_sim_time the wait is logged even before /clock runs.
        self._timer = node.create_timer(WAIT_LOG_PERIOD, self._log_wait,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._log_wait()

    def _log_wait(self) -> None:
        self._log.info(f'waiting for the robot description on {self.topic} (published by '
                       'robot_state_publisher or sim_arm), or set the robot_description '
                       'parameter')

    def _take(self, text: str, source: str) -> None:
        chain = self.gate.offer(text, source)
        if chain is None:
            return
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        c = chain.chain
        self._log.info(f'robot {c.name} from {source}: chain {c.base_link} -> {c.tip_link}, '
                       f'joints {", ".join(chain.joint_names)}')
        self._on_chain(chain)
