"""
Parameter specs shared by the nodes that read the robot's streams (learner, evaluator).

The joints (names, base to tip, and ranges) and the stream checks (pairing tolerance,
future and backward stamps, frame, quaternion norm) mean the same in every node, so they
are declared from one table; only the sentence saying what a node pairs differs.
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
    Return the stream checks: sync_tolerance ... quaternion_tolerance.

    `pair` names what the node pairs, `frame` describes its base_frame.
    """
    return [
        ParamSpec('sync_tolerance', 0.0001, f'Largest stamp difference of a {pair}, s.',
                  as_float(0.0)),
        ParamSpec('max_future_stamp', 1.0, 'Stamps further ahead of the node clock are '
                  'refused, s.', as_float(0.0)),
        ParamSpec('clock_jump_threshold', 1.0, 'A stamp this much before the last one of its '
                  'stream is a clock restart (new epoch, no pair across it), not an '
                  'out-of-order message, s; 0: refuse every backward stamp.', as_float(0.0)),
        ParamSpec('base_frame', 'base', frame, as_str()),
        ParamSpec('quaternion_tolerance', 0.001, 'Largest | |quaternion| - 1 | accepted.',
                  as_float(0.0)),
    ]
