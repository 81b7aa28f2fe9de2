"""
Parameter specs shared by the nodes that read the robot's streams (learner, evaluator).

The joints (names, base to tip, and ranges) and the stream checks (pairing by time:
calibration.pairing.TimePairing, future and backward stamps, frame, quaternion norm) mean
the same in every node, so they are declared from one table; only the sentence saying
what a node pairs differs.
"""

from typing import List

import numpy as np

from .params import as_float, as_float_list, as_str, as_str_list, ParamSpec

__all__ = ['PAPER5_JOINTS', 'joint_specs', 'stream_specs']

PAPER5_JOINTS = ['j1', 'j2', 'j3', 'j4', 'j5']
_QUARTER = float(np.pi / 4)


def joint_specs(limits_of: str = '') -> List[ParamSpec]:
    """Return joint_names, joint_lower, joint_upper (paper5 defaults) for `limits_of`."""
    return [
        ParamSpec('joint_names', PAPER5_JOINTS, 'Joint names, base to tip.', as_str_list()),
        ParamSpec('joint_lower', [-_QUARTER] * 5, f'Lower joint limits{limits_of}, rad.',
                  as_float_list()),
        ParamSpec('joint_upper', [_QUARTER] * 5, f'Upper joint limits{limits_of}, rad.',
                  as_float_list()),
    ]


def stream_specs(pair: str, frame: str) -> List[ParamSpec]:
    """
    Return the stream checks: pose_time_offset ... quaternion_tolerance.

    `pair` names what the node pairs, `frame` describes its base_frame.
    """
    return [
        ParamSpec('pose_time_offset', 0.0, f'Pairing of a {pair}: end_effector_pose stamp '
                  'minus its capture time (positive when the tracker stamps on arrival), s; '
                  'the joints are interpolated at stamp - offset.', as_float(-1.0, 1.0)),
        ParamSpec('max_joint_state_gap', 0.2, 'Pairing: largest gap between the two joint '
                  'states bracketing a pose, s.', as_float(0.0, low_open=True)),
        ParamSpec('pair_timeout', 0.5, 'Pairing: a pose not bracketed by joint states this '
                  'long after its arrival is dropped (counted), s.',
                  as_float(0.0, low_open=True)),
        ParamSpec('max_joint_speed', [10.0], 'Joint states implying a speed above this '
                  'against the previous one are refused (joint_speed), rad/s: one value or '
                  'one per joint.', as_float_list(low=0.0)),
        ParamSpec('max_future_stamp', 1.0, 'Stamps further ahead of the node clock are '
                  'refused, s.', as_float(0.0)),
        ParamSpec('clock_jump_threshold', 1.0, 'A stamp this much before the last one of its '
                  'stream is a clock restart (new epoch, no pair across it), not an '
                  'out-of-order message, s; 0: refuse every backward stamp.', as_float(0.0)),
        ParamSpec('base_frame', 'base', frame, as_str()),
        ParamSpec('quaternion_tolerance', 0.001, 'Largest | |quaternion| - 1 | accepted.',
                  as_float(0.0)),
    ]
