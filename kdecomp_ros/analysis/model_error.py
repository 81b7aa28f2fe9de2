"""
A model's error on the recorded pairs of a bag: against time and each joint's position.

What `kdecomp evaluate` writes: error_vs_time.png, error_vs_joints.png and report.md, so a
user sees where in the run and where in each joint's range the model is off (a joint range
the robot never reached in training shows as a rising error at one end).
"""

from pathlib import Path
from typing import List

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from ..core.metrics import pose_errors, summarize  # noqa: E402

__all__ = ['write_model_error']

# Bins of a joint's range in which the error is averaged on the per-joint plot.
_JOINT_BINS = 20


def _plot_time(t: np.ndarray, position_mm: np.ndarray, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, position_mm, '.', markersize=2, color='tab:blue')
    ax.set_yscale('log')
    ax.set_xlabel('time in the bag [s]')
    ax.set_ylabel('position error [mm]')
    ax.set_title('model error on the recorded pairs')
    ax.grid(True, which='both', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_joints(q: np.ndarray, position_mm: np.ndarray, names: List[str],
                 path: Path) -> None:
    cols = min(3, len(names))
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for j, name in enumerate(names):
        ax = axes[j // cols][j % cols]
        edges = np.linspace(q[:, j].min(), q[:, j].max() + 1e-12, _JOINT_BINS + 1)
        which = np.clip(np.digitize(q[:, j], edges) - 1, 0, _JOINT_BINS - 1)
        means = [position_mm[which == b].mean() if np.any(which == b) else np.nan
                 for b in range(_JOINT_BINS)]
        ax.plot(q[:, j], position_mm, '.', markersize=1, color='0.7')
        ax.plot((edges[:-1] + edges[1:]) / 2, means, '-o', markersize=3, color='tab:red')
        ax.set_yscale('log')
        ax.set_xlabel(f'{name} [rad]')
        ax.set_ylabel('position error [mm]')
        ax.grid(True, which='both', alpha=0.3)
    for k in range(len(names), rows * cols):
        axes[k // cols][k % cols].axis('off')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_model_error(model, t: np.ndarray, q: np.ndarray, T: np.ndarray,
                      names: List[str], out: Path, title: str) -> dict:
    """Write the plots and report.md to `out`; return the error summary (mm, deg)."""
    T_model = model.predict(q)
    position_mm, _ = pose_errors(T_model, T)
    summary = summarize(T_model, T)
    plots = [out / 'error_vs_time.png', out / 'error_vs_joints.png']
    _plot_time(t, position_mm, plots[0])
    _plot_joints(q, position_mm, names, plots[1])
    lines = [f'# {title}', '', f'{len(q)} recorded pairs.', '',
             '| metric | value |', '|---|---|']
    lines += [f'| {key} | {value:.4g} |' for key, value in summary.items()]
    lines += [''] + [f'![{p.stem}]({p.name})' for p in plots] + ['']
    (out / 'report.md').write_text('\n'.join(lines))
    return summary
