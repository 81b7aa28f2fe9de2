"""
The forward-kinematics query protocol shared by sim_arm, learner and evaluator.

A query is a trajectory_msgs/JointTrajectory on `<prefix>/fk_query` with `joint_names` and
one point per configuration (positions only) and a header stamp unique per request.  The
answer is a geometry_msgs/PoseArray on the sibling topic `<prefix>/fk_answer`: the last
segment of the query topic is replaced by `fk_answer`, poses in query order, header stamp
copied from the query, frame_id the answerer's base frame.
"""

import struct
from typing import Callable

from geometry_msgs.msg import PoseArray
import numpy as np
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from . import qos
from .conversions import pose_msgs_from_matrices
from .fk_cdr import FkCdr
from ..calibration.validation import InvalidMessage, JointMap
from ..contract import FK_ANSWER as ANSWER, FK_QUERY as QUERY

__all__ = ['ANSWER', 'QUERY', 'answer_msg', 'answer_topic', 'parse_query', 'query_msg',
           'serve_fk_queries']


def answer_topic(query_topic: str) -> str:
    """Return the answer topic of a query topic: its last segment replaced by `fk_answer`."""
    head, sep, _ = query_topic.rpartition('/')
    return f'{head}{sep}{ANSWER}'


def query_msg(joint_names, q: np.ndarray, stamp) -> JointTrajectory:
    """Build a query for the configurations q (N, n) with the given header stamp."""
    msg = JointTrajectory(joint_names=list(joint_names))
    msg.header.stamp = stamp
    msg.points = [JointTrajectoryPoint(positions=row) for row in np.asarray(q, float).tolist()]
    return msg


def parse_query(msg: JointTrajectory, joints: JointMap) -> np.ndarray:
    """Return the configurations (N, n) of a query in `joints` order, or InvalidMessage."""
    if not msg.points:
        raise InvalidMessage('empty_query', 'query has no points')
    return np.stack([joints.positions(msg.joint_names, p.positions) for p in msg.points])


def answer_msg(query: JointTrajectory, T: np.ndarray, frame_id: str) -> PoseArray:
    """Build the answer to `query`: poses T (N, 4, 4) in query order, stamp copied."""
    msg = PoseArray(poses=pose_msgs_from_matrices(T))
    msg.header.stamp = query.header.stamp
    msg.header.frame_id = frame_id
    return msg


def serve_fk_queries(node, joints: JointMap, fk: Callable[[np.ndarray], np.ndarray],
                     frame_id: str, reject: Callable[[str, InvalidMessage], None]) -> None:
    """
    Answer `~/fk_query` on `~/fk_answer` with the poses fk(q) (N, 4, 4) in `frame_id`.

    Queries are taken as CDR bytes and answered as bytes (ros/fk_cdr.py: a 1000-point test
    set costs ~1 ms instead of ~15 ms on the node's thread); one in another layout goes
    through the messages.  A query that cannot be parsed goes to `reject` (the node's
    rejection counter) unanswered.
    """
    answers = node.create_publisher(PoseArray, f'~/{ANSWER}', qos.QUERY)
    cdr = FkCdr(frame_id)

    def on_query(data: bytes) -> None:
        try:
            parsed = cdr.parse(data)
        except (struct.error, UnicodeDecodeError):
            parsed = None                   # bytes cut short: the message path says why
        try:
            if parsed is None:
                msg = deserialize_message(data, JointTrajectory)
                answers.publish(answer_msg(msg, fk(parse_query(msg, joints)), frame_id))
                return
            stamp, names, positions = parsed
            if not len(positions):
                raise InvalidMessage('empty_query', 'query has no points')
            answers.publish(cdr.answer(stamp, fk(joints.rows(names, positions))))
        except InvalidMessage as exc:
            reject(QUERY, exc)

    node.create_subscription(JointTrajectory, f'~/{QUERY}', on_query, qos.QUERY, raw=True)
