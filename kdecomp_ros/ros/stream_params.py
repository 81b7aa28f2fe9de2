"""
Parameter specs shared by the nodes that read the robot's streams (learner, evaluator).

The robot description and its chain (base_link, tip_link: also sim_arm's), the joints
(names, base to tip, and the calibration workspace) and the stream checks (pairing by time:
calibration.pairing.TimePairing, future and backward stamps, frame, quaternion norm) mean
the same in every node, so they are declared from one table; only the sentence saying what a
node pairs differs.
"""

from typing import List

from .params import as_float, as_float_list, as_str, as_str_list, ParamSpec

__all__ = ['joint_specs', 'link_specs', 'stream_specs']


def link_specs() -> List[ParamSpec]:
    """Return base_link and tip_link: the ends of the chain in a URDF."""
    return [
        ParamSpec('base_link', '', 'URDF robots: first link of the chain; empty: the URDF '
                  'root.', as_str()),
        ParamSpec('tip_link', '', 'URDF robots: last link of the chain; empty: the only tip '
                  'below base_link reached through movable joints (fingers make it ambiguous).',
                  as_str()),
    ]


def joint_specs(workspace_of: str = '') -> List[ParamSpec]:
    """
    Return robot_description, base_link, tip_link, joint_names, joint_lower, joint_upper.

    All empty by default: the joints and their ranges come from the description.
    `workspace_of` says what else lies in the workspace (the evaluator's test set).
    """
    return [
        ParamSpec('robot_description', '', 'URDF text of the robot; empty: from the '
                  'robot_description topic (as robot_state_publisher and sim_arm publish it), '
                  'waited for.', as_str()),
        *link_specs(),
        ParamSpec('joint_names', [], 'Expected joints of the chain, base to tip (a check); '
                  'empty: from the description.', as_str_list(non_empty=False)),
        ParamSpec('joint_lower', [], f'Lower ends of the calibration workspace{workspace_of}, '
                  'rad (m for a prismatic joint), inside the URDF limits; empty: the URDF '
                  'limits (a continuous joint needs a workspace).', as_float_list()),
        ParamSpec('joint_upper', [], f'Upper ends of the calibration workspace{workspace_of}, '
                  'rad (m for a prismatic joint), inside the URDF limits; empty: the URDF '
                  'limits.', as_float_list()),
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
                  'one per joint; at most 2x the velocity limits the robot description '
                  'states.', as_float_list(low=0.0)),
        ParamSpec('max_future_stamp', 1.0, 'Stamps further ahead of the node clock are '
                  'refused, s.', as_float(0.0)),
        ParamSpec('clock_jump_threshold', 1.0, 'A stamp this much before the last one of its '
                  'stream is a clock restart (new epoch, no pair across it), not an '
                  'out-of-order message, s; 0: refuse every backward stamp.', as_float(0.0)),
        ParamSpec('base_frame', 'base', frame, as_str()),
        ParamSpec('quaternion_tolerance', 0.001, 'Largest | |quaternion| - 1 | accepted.',
                  as_float(0.0)),
    ]
