"""Error metrics of docs/DESIGN.md: position error in mm, orientation error in degrees."""

import numpy as np

from .se3 import rotation_angle

__all__ = ['pose_errors', 'summarize']


def pose_errors(T_pred: np.ndarray, T_true: np.ndarray):
    """Per-sample position error ||p_pred - p_true|| (mm) and angle of R_pred^T R_true (deg)."""
    pos = np.linalg.norm(T_pred[..., :3, 3] - T_true[..., :3, 3], axis=-1) * 1000.0
    rot = np.degrees(rotation_angle(T_pred[..., :3, :3], T_true[..., :3, :3]))
    return pos, rot


def summarize(T_pred: np.ndarray, T_true: np.ndarray) -> dict:
    """mean/std/q95/max of both errors, keys named with their units."""
    pos, rot = pose_errors(T_pred, T_true)
    return {
        'mean_mm': float(pos.mean()), 'std_mm': float(pos.std()),
        'q95_mm': float(np.quantile(pos, 0.95)), 'max_mm': float(pos.max()),
        'mean_deg': float(rot.mean()), 'std_deg': float(rot.std()),
        'q95_deg': float(np.quantile(rot, 0.95)), 'max_deg': float(rot.max()),
    }
