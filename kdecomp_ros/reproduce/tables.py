"""Table I and the CSV / Markdown writers of the reproduction."""

import csv
import math
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

__all__ = ['PAPER_TABLE1', 'samples_at_precision', 'table1', 'write_csv', 'markdown_table',
           'write_markdown']

# Table I of the paper: precision [mm], n_s, n_d, ln(n_s)/ln(n_d/2) (None: left blank).
PAPER_TABLE1 = [
    (1100, 1, 2, None), (760, 16, 10, 1.72), (520, 576, 32, 2.29), (390, 864, 40, 2.26),
    (270, 1296, 52, 2.2), (140, 2916, 105, 2.01), (40, 8748, 162, 2.07),
    (30, 11664, 225, 1.98), (20, 20736, 300, 1.98), (10, 36864, 400, 1.98),
    (4.2, 65536, 512, 2.00), (1.3, 200000, 945, 1.98), (0.3, 390625, 1250, 2.00),
]


def samples_at_precision(samples: Sequence[float], errors: Sequence[float], precision: float):
    """
    Find the samples at which a measured curve first reaches `precision`, interpolated log-log.

    Returns (n, how): how is 'interpolated', 'first point' (already reached by the
    smallest model, n is its sample count) or 'not reached' (n is None).
    """
    order = np.argsort(samples, kind='stable')
    s = np.asarray(samples, dtype=float)[order]
    e = np.asarray(errors, dtype=float)[order]
    below = np.flatnonzero(e <= precision)
    if not len(below):
        return None, 'not reached'
    i = int(below[0])
    if i == 0:
        return float(s[0]), 'first point'
    e0, e1 = max(e[i - 1], 1e-12), max(e[i], 1e-12)
    t = 0.0 if e0 == e1 else (math.log(precision) - math.log(e0)) / (math.log(e1) - math.log(e0))
    return float(math.exp(math.log(s[i - 1]) + t * (math.log(s[i]) - math.log(s[i - 1])))), \
        'interpolated'


def _ratio(n_s: Optional[float], n_d: Optional[float]) -> Optional[float]:
    if n_s is None or n_d is None or n_d / 2.0 <= 1.0 or n_s <= 1.0:
        return None
    return math.log(n_s) / math.log(n_d / 2.0)


def table1(rows: List[dict], metric: str = 'mean_mm',
           levels: Optional[Sequence[float]] = None) -> List[dict]:
    """
    Our Table I: n_s, n_d and ln(n_s)/ln(n_d/2) at the paper's precision levels.

    `rows` are the aggregated rows of the paper8 offline sweep (models 'single' and
    'decomposition'); the precision is measured by `metric` (the paper's is the mean error).
    """
    curves = {}
    for model in ('single', 'decomposition'):
        part = [r for r in rows if r['model'] == model]
        curves[model] = ([r['samples'] for r in part], [r[metric] for r in part])
    out = []
    paper = {p[0]: p for p in PAPER_TABLE1}
    for precision in (levels or [p[0] for p in PAPER_TABLE1]):
        n_s, how_s = samples_at_precision(*curves['single'], precision)
        n_d, how_d = samples_at_precision(*curves['decomposition'], precision)
        ref = paper.get(precision, (precision, None, None, None))
        out.append({'precision_mm': precision, 'metric': metric,
                    'paper_n_s': ref[1], 'paper_n_d': ref[2], 'paper_ratio': ref[3],
                    'n_s': n_s, 'n_d': n_d, 'ratio': _ratio(n_s, n_d),
                    'n_s_how': how_s, 'n_d_how': how_d})
    return out


def _text(value, fmt: Optional[str] = None) -> str:
    if value is None:
        return ''
    if isinstance(value, float):
        if math.isnan(value):
            return ''
        return format(value, fmt or '.4g')
    if isinstance(value, (list, tuple)):
        return ' '.join(map(str, value))
    return str(value)


def write_csv(path: Path, rows: List[dict], columns: Optional[Sequence[str]] = None) -> None:
    """Rows of dicts to a CSV file; floats at full precision (repr)."""
    columns = list(columns or (rows[0].keys() if rows else []))
    with open(path, 'w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, extrasaction='ignore')
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ('' if row.get(k) is None else row.get(k)) for k in columns})


def markdown_table(rows: List[dict], columns: Sequence[str],
                   headers: Optional[Sequence[str]] = None,
                   formats: Optional[dict] = None) -> str:
    """Format selected columns as a GitHub-flavoured Markdown table."""
    formats = formats or {}
    headers = list(headers or columns)
    lines = ['| ' + ' | '.join(headers) + ' |',
             '|' + '|'.join('---:' for _ in headers) + '|']
    for row in rows:
        lines.append('| ' + ' | '.join(_text(row.get(c), formats.get(c)) for c in columns) + ' |')
    return '\n'.join(lines) + '\n'


def write_markdown(path: Path, title: str, sections: Sequence[str]) -> None:
    """Write a Markdown file: a title, then paragraphs and tables."""
    text = f'# {title}\n\n' + '\n'.join(s.rstrip() + '\n' for s in sections)
    Path(path).write_text(text)
