"""
Figures of the reproduction, drawn with matplotlib's Agg backend (no display needed).

Each function takes the rows produced by the experiment modules and writes one PNG.
Error bars are the standard deviation over repeated seeds.
"""

from pathlib import Path
from typing import List, Optional, Sequence

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

__all__ = ['DPI', 'plot_gmm', 'plot_offline', 'plot_online', 'plot_table1']

DPI = 100
_STYLE = {'single': ('tab:red', 's', 'single PSOM'),
          'decomposition': ('tab:blue', 'o', 'decomposition')}


def _label_points(ax, xs, ys, labels, every: int, color) -> None:
    """Label uniform grids and every `every`-th point with its grid, like the paper."""
    for i, (x, y, label) in enumerate(zip(xs, ys, labels)):
        digits = label.replace(',', '')
        uniform = len(set(digits)) == 1
        if uniform or i % every == 0 or i == len(xs) - 1:
            ax.annotate(label, (x, y), textcoords='offset points', xytext=(4, 4),
                        fontsize=6, color=color, rotation=20)


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def plot_offline(rows: List[dict], path: Path, title: str, metric: str = 'mean_mm',
                 logx: bool = True, logy: bool = True, xlim=None, ylim=None,
                 names: Optional[dict] = None, label_every: int = 4) -> None:
    """Error vs samples for the single network and the decomposition (Figs. 2-6)."""
    fig, ax = plt.subplots(figsize=(7, 5))
    for model in ('single', 'decomposition'):
        part = [r for r in rows if r['model'] == model]
        if xlim:
            part = [r for r in part if xlim[0] <= r['samples'] <= xlim[1]]
        if not part:
            continue
        part.sort(key=lambda r: r['samples'])
        xs = np.array([r['samples'] for r in part], dtype=float)
        ys = np.array([r[metric] for r in part])
        err = np.array([r.get(metric + '_seed_std', 0.0) for r in part])
        color, marker, name = _STYLE[model]
        name = (names or {}).get(model, name)
        ax.errorbar(xs, ys, yerr=err, color=color, marker=marker, markersize=3, capsize=2,
                    linewidth=1, label=name)
        _label_points(ax, xs, ys, [r['grid'] for r in part], label_every, color)
    if logx:
        ax.set_xscale('log')
    if logy:
        ax.set_yscale('log')
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)
    ax.set_xlabel('training samples (observed poses)')
    what = '95 % quantile' if metric.startswith('q95') else 'mean'
    ax.set_ylabel(f'{what} position error on the test set [mm]')
    ax.set_title(title)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    _save(fig, path)


def plot_table1(table: List[dict], path: Path, title: str) -> None:
    """Plot samples needed per precision: ours (lines), the paper's Table I (crosses)."""
    fig, ax = plt.subplots(figsize=(7, 5))
    p = np.array([r['precision_mm'] for r in table], dtype=float)
    for key, color, name in (('n_s', 'tab:red', 'single'), ('n_d', 'tab:blue', 'decomposition')):
        ours = np.array([np.nan if r[key] is None else r[key] for r in table], dtype=float)
        paper = np.array([np.nan if r['paper_' + key] is None else r['paper_' + key]
                          for r in table], dtype=float)
        ax.plot(p, ours, color=color, marker='o', label=f'{name} (ours)')
        ax.plot(p, paper, color=color, marker='x', linestyle=':', label=f'{name} (paper)')
    for r in table:
        if r['ratio'] is not None and r['n_s'] is not None:
            ax.annotate(f'{r["ratio"]:.2f}', (r['precision_mm'], r['n_s']),
                        textcoords='offset points', xytext=(3, 5), fontsize=7)
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.invert_xaxis()
    ax.set_xlabel('precision (mean position error) [mm]')
    ax.set_ylabel('samples needed')
    ax.set_title(title + '\n(numbers: our ln(n_s)/ln(n_d/2))')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_online(rows: List[dict], path: Path, title: str, names: dict,
                colors: Sequence[str] = ('tab:red', 'tab:blue', 'tab:green', 'tab:purple',
                                         'tab:orange')) -> None:
    """Learning curves after a deformation: mean error vs samples seen, std over seeds."""
    fig, ax = plt.subplots(figsize=(7, 5))
    for (run, name), color in zip(names.items(), colors):
        part = [r for r in rows if r['run'] == run]
        xs = np.array([r['samples_seen'] for r in part])
        ys = np.array([r['mean_mm'] for r in part])
        err = np.array([r['mean_mm_seed_std'] for r in part])
        ax.errorbar(xs, ys, yerr=err, color=color, marker='.', markersize=3, capsize=2,
                    linewidth=1, label=name)
    ax.set_xlabel('online samples')
    ax.set_ylabel('mean position error on the test set [mm]')
    ax.set_ylim(bottom=0)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    _save(fig, path)


def plot_gmm(rows: List[dict], path: Path, title: str) -> None:
    """Fig. 10: GMM single vs 2-chain decomposition, mean error vs samples (log-log)."""
    names = {'single': 'single GMM (random samples)', 'decomposition': 'decomposition (2 GMMs)'}
    plot_offline(rows, path, title, names=names, label_every=1)
