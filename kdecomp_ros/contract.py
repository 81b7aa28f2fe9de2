"""
The graph contract, spelled out once: names every node, client and analysis agrees on.

ROS-free (no rclpy, no message types), so the analysis of a recorded bag, the demo client,
the benchmarks and the tests can read it without a graph.  docs/ROS.md is the public
description; a name changed here changes the public contract.
"""

from typing import Tuple

__all__ = [
    'COMMAND_JOINT_STATE', 'COMMAND_JOINT_TRAJECTORY', 'COMMAND_TYPES',
    'CONDITION_CLOCK_MISMATCH', 'CONDITION_SECOND_JOINT_SOURCE', 'CONDITION_TRACKER_FROZEN',
    'CONDITION_TRACKER_SILENT', 'CONDITION_UNLEARNABLE_DEFORMATION',
    'DIAGNOSTICS', 'END_EFFECTOR_POSE', 'ERROR_KEYS', 'EVALUATOR_NODE', 'FK_ANSWER',
    'FK_QUERY', 'IK_GOAL', 'IK_SOLUTION', 'JOINT_COMMAND', 'JOINT_STATES', 'JOINT_TRAJECTORY',
    'KEY_ADAPTATIONS_REVERTED', 'KEY_CHAINS', 'KEY_CLOCK_JUMPS', 'KEY_DRIFTS',
    'KEY_HELD_FOR_LAG', 'KEY_HELD_FOR_TIME_OFFSET', 'KEY_HELD_UNLEARNABLE',
    'KEY_LAYER_REFITS', 'KEY_LEARNER_TYPE', 'KEY_MODE',
    'KEY_PAIRS', 'KEY_PAIRS_THINNED', 'KEY_PHASE',
    'KEY_POSES_DROPPED', 'KEY_POSES_SKIPPED', 'KEY_PREDICTIONS', 'KEY_PREDICTIONS_SKIPPED',
    'KEY_RATE_HZ', 'KEY_REFITS', 'KEY_REFITS_SKIPPED', 'KEY_REJECTED', 'KEY_RESIDUAL_LAG_MS',
    'KEY_SAMPLES_LEARNED', 'KEY_SAMPLES_REJECTED', 'KEY_SHIFTS', 'KEY_SHIFTS_REVERTED',
    'KEY_STALE_POSES',
    'KEY_TIME_OFFSET_ESTIMATED', 'KEY_TIME_OFFSET_LAST_MS', 'KEY_TIME_OFFSET_MS',
    'KEY_UNEXPLAINED_SHIFTS', 'KEY_UPDATES_REFUSED', 'LEARNER_NODE', 'LEARNER_PREDICTED_POSE',
    'LEARNER_SAMPLE_PREDICTION', 'LEARNER_STATUS',
    'LEVEL_NAMES', 'METRIC_KEYS', 'N_TEST', 'ONLINE_STATUS', 'PHASES', 'PHASE_IDLE',
    'PHASE_OFFLINE', 'PHASE_ONLINE', 'PREDICTED_POSE', 'RECORDER_NODE', 'ROBOT_DESCRIPTION',
    'SAMPLE_PREDICTION', 'SAVE_MODEL', 'SIM_ARM_NODE', 'START_OFFLINE_PHASE', 'STATUS_LEARNER',
    'STATUS_ONLINE', 'STATUS_TEST_SET', 'TEST_SET_STATUS', 'dropped_key', 'rejected_key',
    'status_name', 'status_what',
]

# -- topics and services (relative names resolve in the node's namespace) -----------------
JOINT_STATES = 'joint_states'
END_EFFECTOR_POSE = 'end_effector_pose'
JOINT_COMMAND = 'joint_command'
JOINT_TRAJECTORY = 'joint_trajectory'               # a joint_trajectory_controller's input
ROBOT_DESCRIPTION = 'robot_description'             # URDF text (std_msgs/String), latched
DIAGNOSTICS = '/diagnostics'
PREDICTED_POSE = '~/predicted_pose'
LEARNER_PREDICTED_POSE = 'learner/predicted_pose'   # PREDICTED_POSE seen from outside
# The prediction of every pair used online, made before learning it, with the pose's stamp.
SAMPLE_PREDICTION = '~/sample_prediction'
LEARNER_SAMPLE_PREDICTION = 'learner/sample_prediction'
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

# -- how the learner commands the arm in the offline phase (parameter command_type) ------
COMMAND_JOINT_STATE = 'joint_state'            # sensor_msgs/JointState on JOINT_COMMAND
COMMAND_JOINT_TRAJECTORY = 'joint_trajectory'  # one-point JointTrajectory on JOINT_TRAJECTORY
COMMAND_TYPES: Tuple[str, ...] = (COMMAND_JOINT_STATE, COMMAND_JOINT_TRAJECTORY)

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
KEY_PREDICTIONS_SKIPPED = 'predictions_skipped'  # joint states shed (stale in a batch)
KEY_POSES_SKIPPED = 'poses_skipped'          # pairs shed: the learner was behind
KEY_UPDATES_REFUSED = 'updates_refused'   # pairs the online guards did not learn from
KEY_SHIFTS = 'shifts'                        # persistent shifts the online guards accepted
KEY_SHIFTS_REVERTED = 'shifts_reverted'      # of those, undone: the stream contradicted them
KEY_UNEXPLAINED_SHIFTS = 'unexplained_shifts'  # of those, beyond the deformation layer
KEY_ADAPTATIONS_REVERTED = 'adaptations_reverted'  # of those, worse than none: undone, held
KEY_HELD_UNLEARNABLE = 'held_unlearnable'    # pairs not learned since, the mode held
KEY_DRIFTS = 'drifts'                        # deformations under the shift limit, by the layer
KEY_LAYER_REFITS = 'layer_refits'            # refits of the opened layer to recent samples
KEY_LAYER_STEPS_REFUSED = 'layer_steps_refused'  # of those, steps beyond the layer's prior
KEY_REFITS = 'refits'                        # concurrent refits of the replay memory started
KEY_REFITS_SKIPPED = 'refits_skipped'        # not started: a worker's refit still running
KEY_RESIDUAL_LAG_MS = 'residual_lag_ms'      # joint states behind the poses, left after pairing
KEY_HELD_FOR_LAG = 'held_for_lag'            # moving pairs that only fed that estimate
KEY_PAIRS = 'pairs'                          # poses paired with interpolated joints
KEY_PAIRS_THINNED = 'pairs_thinned'          # pairs beyond max_learn_rate_hz, not learned
KEY_POSES_DROPPED = 'poses_dropped'          # accepted poses never paired (all reasons)
KEY_STALE_POSES = 'stale_poses'              # bit-identical poses while the joints moved
KEY_TIME_OFFSET_MS = 'time_offset_ms'        # pose stamp minus capture time in use, ms
KEY_TIME_OFFSET_ESTIMATED = 'time_offset_estimated'   # the value in use is a sure estimate
KEY_TIME_OFFSET_LAST_MS = 'time_offset_last_ms'       # the newest estimate, sure or not
KEY_HELD_FOR_TIME_OFFSET = 'held_for_time_offset'     # moving pairs not learned: offset unsure
_REJECTED_PREFIX = 'rejected_'
_DROPPED_PREFIX = 'dropped_'
# Conditions the learner status WARNs about, by name (the message starts with the name).
CONDITION_CLOCK_MISMATCH = 'clock_mismatch'
CONDITION_TRACKER_FROZEN = 'tracker_frozen'
CONDITION_TRACKER_SILENT = 'tracker_silent'
CONDITION_SECOND_JOINT_SOURCE = 'second_joint_states_source'
CONDITION_UNLEARNABLE_DEFORMATION = 'unlearnable_deformation'

# -- value keys of the evaluator statuses (and of every error summary) ------------------
# The keys of an error summary (core.metrics.summarize), in mm and degrees.
ERROR_KEYS: Tuple[str, ...] = ('mean_mm', 'std_mm', 'q95_mm', 'max_mm', 'mean_deg', 'q95_deg')
N_TEST = 'n_test'
METRIC_KEYS: Tuple[str, ...] = ERROR_KEYS + (N_TEST,)
KEY_REJECTED = 'rejected'    # evaluator: messages it refused, all reasons


def status_name(node_name: str, what: str, namespace: str = '/') -> str:
    """
    Return the diagnostics status name `<node name>: <what>`, its namespace first.

    In the root namespace `learner: learner`; in `/robot3` `robot3/learner: learner`, so
    that the statuses of robots in their own namespaces (one /diagnostics) stay apart.
    """
    prefix = namespace.strip('/')
    return f'{prefix}/{node_name}: {what}' if prefix else f'{node_name}: {what}'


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


def dropped_key(reason: str) -> str:
    """Return the learner status key counting the poses dropped unpaired for one `reason`."""
    return f'{_DROPPED_PREFIX}{reason}'
