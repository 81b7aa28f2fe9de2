"""
Inverse kinematics on a learned (composed) model: damped least squares with restarts.

The model is anything with `predict(q) -> (N, 4, 4)` and `jacobian(q) -> (N, n, 4, 4)`
(a `Decomposition`, whose Jacobian is eq. 12).  The error of a configuration is the
6-vector (p_goal - p(q), w * r), r the rotation vector of R_goal R(q)^T (world frame) and
w the `orientation_weight` in metres per radian (0: position only).  Each iteration solves
dq = J^T (J J^T + lam^2 I)^-1 e (the same as (J^T J + lam^2 I)^-1 J^T e) with
Levenberg-Marquardt damping (lam shrinks after a step that lowers the error and grows
after one that does not, which is then undone), and projects q onto the joint limits
(joints on a limit that the step pushes outwards are left out of that step).
All restarts run together as one batch: the first starts from `q0` (or the middle of the
ranges), the others from uniform random configurations.  The result is the restart with
the smallest weighted residual; iterations stop as soon as one restart meets the
tolerances.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ['IKResult', 'solve_ik']


@dataclass
class IKResult:
    """An IK answer: the configuration and its residual on the model it was solved on."""

    q: np.ndarray
    position_residual_m: float
    orientation_residual_rad: float
    converged: bool
    iterations: int
    restarts: int


def _errors(T: np.ndarray, T_goal: np.ndarray, weight: float) -> np.ndarray:
    """(N, 6) errors: position (m) and weighted world-frame rotation vector."""
    dp = T_goal[:3, 3] - T[:, :3, 3]
    R_err = T_goal[:3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2)
    rv = Rotation.from_matrix(R_err).as_rotvec()
    return np.hstack([dp, weight * rv])


def _jacobian(dT: np.ndarray, T: np.ndarray, weight: float) -> np.ndarray:
    """(N, 6, n) geometric Jacobian from the pose derivatives (N, n, 4, 4)."""
    Jp = np.swapaxes(dT[:, :, :3, 3], 1, 2)                       # (N, 3, n)
    # dR R^T is skew: its axial vector is the angular velocity of each joint.
    W = dT[:, :, :3, :3] @ np.swapaxes(T[:, None, :3, :3], -1, -2)
    omega = np.stack([W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0],
                      W[..., 1, 0] - W[..., 0, 1]], axis=-1) / 2.0   # (N, n, 3)
    return np.concatenate([Jp, weight * np.swapaxes(omega, 1, 2)], axis=1)


def _step(J: np.ndarray, e: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Damped least-squares steps (N, n) for Jacobians (N, 6, n) and errors (N, 6)."""
    n = J.shape[2]
    Jt = np.swapaxes(J, 1, 2)
    damp = (lam ** 2)[:, None, None]
    if n <= 6:
        return np.linalg.solve(Jt @ J + damp * np.eye(n), Jt @ e[..., None])[..., 0]
    # Redundant arms: the same step through the smaller 6x6 system.
    return (Jt @ np.linalg.solve(J @ Jt + damp * np.eye(6), e[..., None]))[..., 0]


def solve_ik(model, T_goal: np.ndarray, lower, upper, restarts: int = 8,
             rng: Optional[np.random.Generator] = None, q0: Optional[np.ndarray] = None,
             orientation_weight: float = 0.5, max_iterations: int = 300,
             position_tolerance: float = 1e-6, orientation_tolerance: float = 1e-5,
             damping: float = 1e-2) -> IKResult:
    """
    Solve model(q) = T_goal for q inside [lower, upper] (see the module docstring).

    `converged` is True when the best restart has position residual <= position_tolerance
    (m) and, unless orientation_weight is 0, orientation residual <= orientation_tolerance
    (rad).  An unreachable goal still returns the best configuration found, with its
    residuals, and converged False.
    """
    T_goal = np.asarray(T_goal, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if T_goal.shape != (4, 4) or not np.all(np.isfinite(T_goal)):
        raise ValueError('T_goal must be a finite 4x4 transform')
    if lower.shape != upper.shape or np.any(lower > upper):
        raise ValueError('lower and upper need one entry per joint, lower <= upper')
    n = len(lower)
    restarts = max(1, int(restarts))
    rng = rng if rng is not None else np.random.default_rng(0)
    q = rng.uniform(lower, upper, size=(restarts, n))
    q[0] = (lower + upper) / 2.0 if q0 is None else np.clip(np.asarray(q0, float), lower, upper)
    weight = float(orientation_weight)
    lam = np.full(restarts, float(damping))
    T = model.predict(q)
    e = _errors(T, T_goal, weight)
    cost = np.sum(e ** 2, axis=1)
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        pos = np.linalg.norm(e[:, :3], axis=1)
        rot = np.linalg.norm(e[:, 3:], axis=1) / weight if weight > 0 else np.zeros(restarts)
        done = (pos <= position_tolerance) & (rot <= orientation_tolerance)
        if np.any(done):     # one restart is a solution: it is the best one
            break
        J = _jacobian(model.jacobian(q), T, weight)
        dq = _step(J, e, lam)
        # Joints on a limit that the step pushes outwards are frozen and the step is solved
        # again without them (an active set), so the others still make full progress.
        blocked = ((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0))
        if np.any(blocked):
            dq = _step(J * ~blocked[:, None, :], e, lam)
        dq[done] = 0.0
        q_new = np.clip(q + dq, lower, upper)
        T_new = model.predict(q_new)
        e_new = _errors(T_new, T_goal, weight)
        cost_new = np.sum(e_new ** 2, axis=1)
        better = cost_new < cost
        q[better], T[better], e[better], cost[better] = (q_new[better], T_new[better],
                                                         e_new[better], cost_new[better])
        lam = np.where(better, np.maximum(lam / 3.0, 1e-6), np.minimum(lam * 4.0, 1e3))
    best = int(np.argmin(cost))
    pos = float(np.linalg.norm(e[best, :3]))
    rot = float(Rotation.from_matrix(
        T_goal[:3, :3] @ T[best, :3, :3].T).magnitude())
    converged = pos <= position_tolerance and (weight == 0 or rot <= orientation_tolerance)
    return IKResult(q=q[best].copy(), position_residual_m=pos, orientation_residual_rad=rot,
                    converged=bool(converged), iterations=iterations, restarts=restarts)
