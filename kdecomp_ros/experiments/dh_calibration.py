"""
The parametric competitor: DH calibration from observed end-effector poses.

What robot_calibration-style tools do: start from the nominal DH model and estimate
offsets of every joint's a, alpha, d and theta, and of the tool translation, that make the
model's poses match the observed ones, by nonlinear least squares
(scipy.optimize.least_squares, trust-region reflective, finite-difference Jacobian).
Residuals are the position differences (m) and the rotation vector of R_model^T R_observed
times `orientation_weight` (m/rad); a weak Tikhonov term (`regularization`, per unit of
offset) keeps the parameters that the poses cannot tell apart (e.g. a_n and the tool's x)
near the nominal values instead of drifting.

Unlike the model-free learners this needs the nominal model, and it can only represent
what the DH parametrisation can: truths built with `DeformedRobot` (a rotated tool, coupled
joints) are outside its model class.  Truth files for `kdecomp fit --truth` are robot YAML
files with an optional `deformation` block (see `load_truth`).
"""

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
import yaml

from ..core.robot import Robot, robot_from_dict, RobotFileError

__all__ = ['DHCalibration', 'DeformedRobot', 'calibrate_dh', 'load_truth',
           'robot_with_offsets', 'PARAMETERS']

PARAMETERS = ('a', 'alpha', 'd', 'theta')


def robot_with_offsets(nominal: Robot, x: np.ndarray) -> Robot:
    """Return the nominal robot with offsets x = (da, dalpha, dd, dtheta per joint, tool xyz)."""
    n = nominal.n
    x = np.asarray(x, dtype=float)
    if x.shape != (4 * n + 3,):
        raise ValueError(f'expected {4 * n + 3} offsets, got {x.shape}')
    joints = tuple(replace(j, a=j.a + x[i], alpha=j.alpha + x[n + i], d=j.d + x[2 * n + i],
                           theta=j.theta + x[3 * n + i]) for i, j in enumerate(nominal.joints))
    return replace(nominal, joints=joints, tool=nominal.tool + x[4 * n:])


def _residuals(T_model: np.ndarray, T_obs: np.ndarray, weight: float) -> np.ndarray:
    dp = (T_obs[:, :3, 3] - T_model[:, :3, 3]).ravel()
    R = np.swapaxes(T_model[:, :3, :3], -1, -2) @ T_obs[:, :3, :3]
    rv = Rotation.from_matrix(R).as_rotvec().ravel()
    return np.concatenate([dp, weight * rv])


@dataclass
class DHCalibration:
    """Result of `calibrate_dh`: the calibrated robot (usable as a model) and diagnostics."""

    robot: Robot
    offsets: np.ndarray
    success: bool
    nfev: int
    rms_position_m: float
    rms_orientation_rad: float

    kind = 'dh'

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Return the calibrated forward kinematics (N, 4, 4)."""
        return self.robot.fk(np.atleast_2d(q))


def calibrate_dh(nominal: Robot, q: np.ndarray, T: np.ndarray, orientation_weight: float = 0.2,
                 regularization: float = 1e-6, max_nfev: int = 200) -> DHCalibration:
    """Estimate DH and tool offsets of `nominal` from configurations q (M, n) and poses T."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    T = np.asarray(T, dtype=float)
    if q.shape[1] != nominal.n or T.shape != (len(q), 4, 4):
        raise ValueError('q must be (M, n) and T (M, 4, 4) for the nominal robot')
    m = 4 * nominal.n + 3
    reg = np.sqrt(regularization)

    def fun(x):
        return np.concatenate([_residuals(robot_with_offsets(nominal, x).fk(q), T,
                                          orientation_weight), reg * x])

    sol = least_squares(fun, np.zeros(m), method='trf', x_scale=1.0, max_nfev=max_nfev,
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    robot = robot_with_offsets(nominal, sol.x)
    r = _residuals(robot.fk(q), T, 1.0)
    k = 3 * len(q)
    return DHCalibration(robot=robot, offsets=sol.x, success=bool(sol.success),
                         nfev=int(sol.nfev),
                         rms_position_m=float(np.sqrt(np.mean(r[:k] ** 2) * 3)),
                         rms_orientation_rad=float(np.sqrt(np.mean(r[k:] ** 2) * 3)))


class DeformedRobot:
    """
    A robot with deformations standard DH cannot express, for truths in benchmarks.

    `tool_rotation` (rotation vector, rad) rotates the end-effector frame after the tool
    translation (a bent tool).  `coupling` is a list of (joint, source, ratio): the joint
    actually turns by q[joint] + ratio * q[source] (a transmission coupling).  Everything
    else (names, ranges, random configurations) is the base robot's.
    """

    def __init__(self, base: Robot, tool_rotation: Sequence[float] = (0.0, 0.0, 0.0),
                 coupling: Sequence = ()):
        self.base = base
        self.tool_rotation = np.asarray(tool_rotation, dtype=float)
        self.coupling = [(int(j), int(s), float(r)) for j, s, r in coupling]
        self._R = Rotation.from_rotvec(self.tool_rotation).as_matrix()

    def __getattr__(self, name):
        return getattr(self.base, name)

    def fk(self, q) -> np.ndarray:
        """Forward kinematics of the deformed robot, same shapes as `Robot.fk`."""
        q = np.array(q, dtype=float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        q_eff = q.copy()
        for j, s, r in self.coupling:
            q_eff[:, j] += r * q[:, s]
        T = self.base.fk(q_eff)
        T[:, :3, :3] = T[:, :3, :3] @ self._R
        return T[0] if single else T


def load_truth(spec: str):
    """
    Load a truth robot: a preset or robot YAML, optionally with a `deformation` block.

    deformation:
      tool_rotation: [rx, ry, rz]            # rad, rotation vector in the last frame
      coupling: [{joint: j3, source: j2, ratio: 0.05}]
    Without a deformation block this is `load_robot`.
    """
    from ..core.robot import load_robot
    path = Path(spec)
    if not path.suffix:
        return load_robot(spec)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise RobotFileError(f'{spec}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise RobotFileError(f'{spec}: not valid YAML: {str(exc).splitlines()[0]}') from None
    if not isinstance(data, dict):
        raise RobotFileError(f'{spec}: expected a mapping with name and joints')
    data = dict(data)
    deformation = data.pop('deformation', None)
    robot = robot_from_dict(data, source=str(spec))
    if deformation is None:
        return robot
    if not isinstance(deformation, dict):
        raise RobotFileError(f'{spec}: deformation: expected a mapping')
    unknown = sorted(set(deformation) - {'tool_rotation', 'coupling'})
    if unknown:
        raise RobotFileError(f'{spec}: deformation.{unknown[0]}: unknown key')
    rot = deformation.get('tool_rotation', [0.0, 0.0, 0.0])
    if (not isinstance(rot, list) or len(rot) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and np.isfinite(v) for v in rot)):
        raise RobotFileError(f'{spec}: deformation.tool_rotation: expected 3 numbers (rad)')
    names = robot.joint_names
    coupling = []
    for i, entry in enumerate(deformation.get('coupling', []) or []):
        where = f'{spec}: deformation.coupling[{i}]'
        if not isinstance(entry, dict) or set(entry) != {'joint', 'source', 'ratio'}:
            raise RobotFileError(f'{where}: expected {{joint, source, ratio}}')
        if entry['joint'] not in names or entry['source'] not in names:
            raise RobotFileError(f'{where}: joint and source must be joint names')
        ratio = entry['ratio']
        if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) \
                or not np.isfinite(ratio):
            raise RobotFileError(f'{where}.ratio: expected a finite number')
        coupling.append((names.index(entry['joint']), names.index(entry['source']), ratio))
    return DeformedRobot(robot, rot, coupling)
