"""
The graph contract, spelled out once: names every node, client and analysis agrees on.

ROS-free (no rclpy, no message types), so the analysis of a recorded bag, the demo client,
the benchmarks and the tests can read it without a graph.  docs/ROS.md is the public
description; a name changed here changes the public contract.
"""

from typing import Tuple

__all__ = [
    'DIAGNOSTICS', 'END_EFFECTOR_POSE', 'ERROR_KEYS', 'EVALUATOR_NODE', 'FK_ANSWER',
    'FK_QUERY', 'IK_GOAL', 'IK_SOLUTION', 'JOINT_COMMAND', 'JOINT_STATES', 'KEY_CHAINS',
    'KEY_CLOCK_JUMPS', 'KEY_LEARNER_TYPE', 'KEY_MODE', 'KEY_PHASE', 'KEY_PREDICTIONS',
    'KEY_RATE_HZ', 'KEY_REJECTED', 'KEY_SAMPLES_LEARNED', 'KEY_SAMPLES_REJECTED',
    'KEY_UPDATES_REFUSED', 'LEARNER_NODE', 'LEARNER_PREDICTED_POSE', 'LEARNER_STATUS',
    'LEVEL_NAMES', 'METRIC_KEYS',
    'N_TEST', 'ONLINE_STATUS', 'PHASES', 'PHASE_IDLE', 'PHASE_OFFLINE', 'PHASE_ONLINE',
    'PREDICTED_POSE', 'RECORDER_NODE', 'SAVE_MODEL', 'SIM_ARM_NODE', 'START_OFFLINE_PHASE',
    'STATUS_LEARNER', 'STATUS_ONLINE', 'STATUS_TEST_SET', 'TEST_SET_STATUS', 'rejected_key',
    'status_name', 'status_what',
]

# -- topics and services (relative names resolve in the node's namespace) -----------------
JOINT_STATES = 'joint_states'
END_EFFECTOR_POSE = 'end_effector_pose'
JOINT_COMMAND = 'joint_command'
DIAGNOSTICS = '/diagnostics'
PREDICTED_POSE = '~/predicted_pose'
LEARNER_PREDICTED_POSE = 'learner/predicted_pose'   # PREDICTED_POSE seen from outside
FK_QUERY = 'fk_query'                               # `~/fk_query` of sim_arm and learner
FK_ANSWER = 'fk_answer'                             # the sibling answer topic
IK_GOAL = '~/ik_goal'
IK_SOLUTION = '~/ik_solution'
START_OFFLINE_PHASE = '~/start_offline_phase'
SAVE_MODEL = '~/save_model'

# -- default node names (a launch file may rename them; statuses follow the name) --------
SIM_ARM_NODE = 'sim_arm'
LEARNER_NODE = 'learner'
EVALUATOR_NODE = 'evaluator'
RECORDER_NODE = 'recorder'

# -- diagnostics statuses: `<node name>: <what>` ----------------------------------------
STATUS_LEARNER = 'learner'
STATUS_TEST_SET = 'test set'
STATUS_ONLINE = 'online'

# Level names in the order of the DiagnosticStatus levels OK, WARN, ERROR, STALE (0..3).
LEVEL_NAMES: Tuple[str, ...] = ('OK', 'WARN', 'ERROR', 'STALE')

# -- phases of the learner -------------------------------------------------------------
PHASE_IDLE = 'idle'          # untrained, waiting for an offline phase or a model file
PHASE_OFFLINE = 'offline'    # Algorithms 1-2 running; observations go to the arm only
PHASE_ONLINE = 'online'      # trained; pairs are learned in `mode`
PHASES: Tuple[str, ...] = (PHASE_IDLE, PHASE_OFFLINE, PHASE_ONLINE)

# -- value keys of the learner status ----------------------------------------------------
KEY_MODE = 'mode'
KEY_PHASE = 'phase'
KEY_LEARNER_TYPE = 'learner_type'
KEY_CHAINS = 'chains'
KEY_SAMPLES_LEARNED = 'samples_learned'
KEY_PREDICTIONS = 'predictions'
KEY_SAMPLES_REJECTED = 'samples_rejected'
KEY_RATE_HZ = 'rate_hz'
KEY_CLOCK_JUMPS = 'clock_jumps'
KEY_UPDATES_REFUSED = 'updates_refused'   # pairs the online guards did not learn from
_REJECTED_PREFIX = 'rejected_'

# -- value keys of the evaluator statuses (and of every error summary) ------------------
# The keys of an error summary (core.metrics.summarize), in mm and degrees.
ERROR_KEYS: Tuple[str, ...] = ('mean_mm', 'std_mm', 'q95_mm', 'max_mm', 'mean_deg', 'q95_deg')
N_TEST = 'n_test'
METRIC_KEYS: Tuple[str, ...] = ERROR_KEYS + (N_TEST,)
KEY_REJECTED = 'rejected'    # evaluator: messages it refused, all reasons


def status_name(node_name: str, what: str) -> str:
    """Return the diagnostics status name `<node name>: <what>`."""
    return f'{node_name}: {what}'


def status_what(name: str) -> str:
    """Return the `<what>` part of a status name (the whole name when it has none)."""
    return name.rpartition(': ')[2]


# The statuses under the default node names.
LEARNER_STATUS = status_name(LEARNER_NODE, STATUS_LEARNER)
TEST_SET_STATUS = status_name(EVALUATOR_NODE, STATUS_TEST_SET)
ONLINE_STATUS = status_name(EVALUATOR_NODE, STATUS_ONLINE)


def rejected_key(reason: str) -> str:
    """Return the learner status key counting the rejections of one `reason`."""
    return f'{_REJECTED_PREFIX}{reason}'
