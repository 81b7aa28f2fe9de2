"""
The learner node's parameters (docs/ROS.md; config/learner.yaml holds the same defaults).

Kept apart from nodes/learner.py, which only wires the session to the graph; the session
takes the ones it knows (calibration.config.SessionConfig.from_params).
"""

from .commands import OFFLINE_SPECS
from .drain import SHEDDING_SPECS
from .params import (as_bool, as_float, as_float_list, as_int, as_int_or_list, as_str,
                     ParamSpec)
from .spin import EXECUTOR_SPEC
from .stream_params import joint_specs, stream_specs
from ..core.factory import LEARNER_TYPES
from ..core.training import MODES

__all__ = ['SPECS']

SPECS = [
    ParamSpec('mode', 'concurrent', 'Online learning: concurrent (Algorithm 3), n2_only, '
              'n1_only or frozen (settable at run time).', as_str(MODES), dynamic=True),
    ParamSpec('learner_type', 'psom', f'Chain learner: {", ".join(LEARNER_TYPES)} (gmm '
              'learns offline only, so needs mode frozen).', as_str(LEARNER_TYPES)),
    ParamSpec('chains', 2, 'Number of chains d of the decomposition.', as_int(1)),
    ParamSpec('grid', [5], 'Offline grid: nodes per joint, one value for all joints or one '
              'per joint.', as_int_or_list(1)),
    ParamSpec('node_spacing', 'chebyshev', 'Grid node spacing: chebyshev or equidistant.',
              as_str(('chebyshev', 'equidistant'))),
    ParamSpec('learning_rate', [], 'Online rate per chain; empty: the core defaults (1/d '
              'each when concurrent, 1 for the learning chain otherwise) (settable at run '
              'time).', as_float_list(low=0.0, high=1.0), dynamic=True),
    ParamSpec('deformation_layer', True, "Learn the rigid transforms at the learning chains' "
              "ends, their joints' offsets and the pairs' lag first, the chains' weights only "
              'after a shift those leave unexplained (core/deformation_layer.py), in every '
              'mode; false: the weights alone.', as_bool),
    ParamSpec('tracker_orientation_noise', 4.4e-3, "The poses' rotation noise per axis, rad, "
              "beside the 1 mm the learner assumes on their positions: the tracker's "
              'orientation std times 1 mm over its position std (0.25 deg: 0.05 deg at 0.2 '
              "mm). The deformation layer weights a pose's rotation by it "
              '(core.online.pose_noise).', as_float(0.0, low_open=True)),
    ParamSpec('reference', [], 'Reference configuration of Algorithms 1-2, rad, one per '
              'joint; empty: the middle of every joint range.', as_float_list()),
    *joint_specs(),
    ParamSpec('joint_range_margin', 0.1, 'Joint states further than this outside the '
              'calibration workspace are refused (out_of_range), rad.', as_float(0.0)),
    ParamSpec('model_path', '', 'Model file (.npz): loaded at start when it exists, written by '
              '~/save_model; empty: none.', as_str()),
    *stream_specs('joint_states / end_effector_pose pair', 'Expected frame_id of '
                  'end_effector_pose; frame of predicted_pose and fk_answer.'),
    ParamSpec('estimate_time_offset', True, 'Refine pose_time_offset online against the '
              'model once trained; the estimate is used only once it is confident.', as_bool),
    ParamSpec('max_tracker_lag', 0.025, 'Until the time offset estimate is confident, a '
              'moving pair whose residual a tracker lag up to this could explain is not '
              'learned (held_for_time_offset), s.', as_float(0.0)),
    *SHEDDING_SPECS,
    ParamSpec('tracker_timeout', 1.0, 'No end_effector_pose for this long while joint states '
              'arrive is a WARN (tracker_silent), s.', as_float(0.0, low_open=True)),
    *OFFLINE_SPECS,
    ParamSpec('seed', 0, 'Offline phase: seed of the random configurations a training recipe '
              'visits.', as_int(0)),
    ParamSpec('ik_restarts', 8, 'IK on ~/ik_goal: damped-least-squares restarts (the first '
              'from the newest joint state).', as_int(1)),
    ParamSpec('ik_orientation_weight', 0.5, 'IK: weight of the orientation error, m/rad (0: '
              'position only).', as_float(0.0)),
    ParamSpec('ik_tolerance', 1e-4, 'IK: a solution whose model position residual exceeds this '
              '(m) is answered as the best found and logged as unreachable.', as_float(0.0)),
    ParamSpec('diagnostics_period', 1.0, 'Period of the /diagnostics status, s.',
              as_float(0.0, low_open=True)),
    EXECUTOR_SPEC,
]
