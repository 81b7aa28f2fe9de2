"""The summary table of a recorded run, cut into segments at every event."""

from pathlib import Path
from typing import List

import numpy as np

from .bag_data import BagData, event_groups
from .plots import samples_at
from .. import contract

__all__ = ['format_table', 'offset_line', 'segment_rows', 'write_report']


_EVENT_GUARD_S = 0.5


def segment_rows(data: BagData) -> List[dict]:
    """One row per segment between events: test-set error at its peak and at its end."""
    starts = [(0.0, 'start')] + event_groups(data)
    series = data.test_set
    rows = []
    carried = None          # (start, label) of a segment without evaluations
    for i, (t0, label) in enumerate(starts):
        t1 = starts[i + 1][0] if i + 1 < len(starts) else data.duration
        inside = (series.t >= t0) & (series.t < t1)
        if carried is not None:
            # An event too short to be evaluated joins the next segment, so it stays shown.
            t0, label = carried[0], f'{carried[1]}, {label}'
            carried = None
        if not inside.any():
            carried = (t0, label)
            continue
        mean = series.values['mean_mm'][inside]
        # The end value is the last evaluation clearly before the next event: one that
        # lands within milliseconds of it may already see the next deformation.  A STALE
        # evaluation (no number) is skipped when the segment has a measured one.
        measured = inside & np.isfinite(series.values['mean_mm'])
        inside_ok = measured if measured.any() else inside
        settled = inside_ok & (series.t < t1 - _EVENT_GUARD_S)
        last = np.flatnonzero(settled if settled.any() else inside_ok)[-1]
        rows.append({
            'segment': label, 'from_s': t0, 'to_s': t1,
            'samples_learned': float(samples_at(data, np.array([t1]))[0]),
            'peak_mean_mm': float(np.nanmax(mean)) if np.isfinite(mean).any() else np.nan,
            'end_mean_mm': float(series.values['mean_mm'][last]),
            'end_q95_mm': float(series.values['q95_mm'][last]),
            'end_mean_deg': float(series.values['mean_deg'][last]),
        })
    return rows


_COLUMNS = (('segment', 'segment', '{}'), ('from_s', 'from [s]', '{:.1f}'),
            ('to_s', 'to [s]', '{:.1f}'), ('samples_learned', 'samples learned', '{:.0f}'),
            ('peak_mean_mm', 'peak mean [mm]', '{:.3g}'),
            ('end_mean_mm', 'end mean [mm]', '{:.3g}'), ('end_q95_mm', 'end q95 [mm]', '{:.3g}'),
            ('end_mean_deg', 'end mean [deg]', '{:.3g}'))


def format_table(rows: List[dict], markdown: bool = True) -> str:
    """Render segment rows as a Markdown (or aligned plain-text) table."""
    header = [title for _, title, _ in _COLUMNS]
    body = [[fmt.format(row[key]) for key, _, fmt in _COLUMNS] for row in rows]
    if markdown:
        lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
        lines += ['| ' + ' | '.join(cells) + ' |' for cells in body]
        return '\n'.join(lines)
    widths = [max(len(r[i]) for r in [header] + body) for i in range(len(header))]
    return '\n'.join('  '.join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()
                     for cells in [header] + body)


def offset_line(data: BagData) -> str:
    """Say which pose time offset the learner used at the end of the run (its status)."""
    offsets = data.learner.values[contract.KEY_TIME_OFFSET_MS]
    known = offsets[np.isfinite(offsets)]
    if not len(known):
        return 'pose time offset: not in the learner status'
    return f'pose time offset in use at the end: {known[-1]:.2f} ms'


def write_report(data: BagData, plots: List[Path], out: Path) -> Path:
    """Write report.md beside the plots; return its path."""
    rows = segment_rows(data)
    final = data.test_set
    lines = [
        f'# Recalibration run: {data.path.name}', '',
        f'Bag: `{data.path}`, {data.duration:.1f} s, made by `kdecomp analyze`.', '',
        '## Test-set error per segment', '',
        'Segments start at each event (deformation applied to sim_arm, learner phase or '
        'mode change). Peak = largest test-set mean in the segment; end = last evaluation '
        'before the next event.', '',
        format_table(rows), '',
        f'Final test-set error: mean {final.values["mean_mm"][-1]:.3g} mm, '
        f'q95 {final.values["q95_mm"][-1]:.3g} mm, '
        f'mean {final.values["mean_deg"][-1]:.3g} deg '
        f'({final.levels[-1] if final.levels else "?"}).', '',
        f'Learner: {offset_line(data)} (tracker pose stamp minus capture time).', '',
        '## Events', '',
    ]
    lines += [f'- {t:.1f} s: {text}' for t, text in data.events] or ['- none recorded']
    lines += ['', '## Messages', '', '| topic | messages |', '|---|---|']
    lines += [f'| {topic} | {count} |' for topic, count in sorted(data.topic_counts.items())]
    lines += ['', '## Plots', '']
    lines += [f'![{p.stem}]({p.name})' for p in plots]
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n')
    return path
