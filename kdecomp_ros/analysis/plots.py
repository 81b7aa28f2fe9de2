"""Plots of a recorded run: learning curve, online error, joint coverage (PNG, Agg)."""

from pathlib import Path
from typing import List

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from .bag_data import BagData, event_groups  # noqa: E402
from .. import contract  # noqa: E402

__all__ = ['plot_all']


def _mark_events(ax, data: BagData, x_of_t=None) -> None:
    """Draw a numbered vertical line at every event group, labelled in a corner box."""
    labels = []
    for i, (t, text) in enumerate(event_groups(data), start=1):
        x = t if x_of_t is None else x_of_t(t)
        ax.axvline(x, color='0.4', linestyle=':', linewidth=1)
        ax.text(x, 0.99, f' {i}', va='top', ha='left', fontsize=8, color='0.2',
                transform=ax.get_xaxis_transform())
        labels.append(f'{i}: {text}')
    if labels:
        # Outside the axes, on the right, so that it never hides the curves.
        ax.text(1.02, 1.0, 'events\n' + '\n'.join(labels), transform=ax.transAxes,
                fontsize=7, va='top', ha='left', wrap=True,
                bbox={'facecolor': 'white', 'edgecolor': '0.8'})


def _error_axes(ax, series, title: str, xlabel: str, x) -> None:
    ax.plot(x, series.values['mean_mm'], label='mean', color='tab:blue')
    ax.plot(x, series.values['q95_mm'], label='95 % quantile', color='tab:orange')
    ax.set_yscale('log')
    ax.set_xlabel(xlabel)
    ax.set_ylabel('position error [mm]')
    ax.set_title(title)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(loc='upper right', fontsize=8)


def samples_at(data: BagData, t: np.ndarray) -> np.ndarray:
    """Return the samples learned by the learner at times t (its status, held)."""
    if not len(data.learner):
        return np.full(len(t), np.nan)
    idx = np.searchsorted(data.learner.t, t, side='right') - 1
    learned = data.learner.values[contract.KEY_SAMPLES_LEARNED]
    return np.where(idx >= 0, learned[np.clip(idx, 0, None)], 0.0)


def plot_learning_curve(data: BagData, path: Path) -> None:
    """Test-set mean and q95 error vs time and vs samples learned, events marked."""
    fig, (ax_t, ax_s) = plt.subplots(2, 1, figsize=(12, 8))
    series = data.test_set
    _error_axes(ax_t, series, 'Test-set error of the learned model vs time', 'time [s]',
                series.t)
    _mark_events(ax_t, data)
    samples = samples_at(data, series.t)
    _error_axes(ax_s, series, 'Test-set error vs samples learned', 'samples learned', samples)
    _mark_events(ax_s, data, lambda t: float(samples_at(data, np.array([t]))[0]))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_online_error(data: BagData, path: Path) -> None:
    """Prequential error of predicted_pose against the observed pose, over a window."""
    fig, ax = plt.subplots(figsize=(12, 4.5))
    if len(data.online):
        _error_axes(ax, data.online, 'Online (prequential) error: prediction before learning',
                    'time [s]', data.online.t)
        _mark_events(ax, data)
    else:
        ax.set_title('Online (prequential) error: no online status recorded')
        ax.set_xlabel('time [s]')
        ax.set_ylabel('position error [mm]')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_joint_coverage(data: BagData, path: Path) -> None:
    """Histogram of every joint's positions over the run (what the learner was shown)."""
    q = np.degrees(data.joint_positions)
    n = q.shape[1]
    cols = min(n, 4)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 2.6 * rows), squeeze=False)
    for j, ax in enumerate(axes.flat):
        if j >= n:
            ax.axis('off')
            continue
        ax.hist(q[:, j], bins=30, color='tab:green', label=f'{len(q)} states')
        ax.set_title(data.joint_names[j] if j < len(data.joint_names) else f'joint {j + 1}')
        ax.set_xlabel('angle [deg]')
        ax.set_ylabel('joint states')
        ax.legend(fontsize=7)
    fig.suptitle('Joint coverage of the recorded joint states')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_all(data: BagData, out: Path) -> List[Path]:
    """Write the three plots into `out`; return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / 'learning_curve.png', out / 'online_error.png', out / 'joint_coverage.png']
    plot_learning_curve(data, paths[0])
    plot_online_error(data, paths[1])
    plot_joint_coverage(data, paths[2])
    return paths
