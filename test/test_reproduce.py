"""`kdecomp reproduce all --quick`: files, valid PNGs, CSV columns and the key directions."""

import csv
import math

from kdecomp_ros.cli.main import main
import numpy as np
from PIL import Image
import pytest

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
FIGURES = ('table1', 'fig2', 'fig3', 'fig4', 'fig5', 'fig6', 'fig7', 'fig8', 'fig9', 'fig10')
TABLES = ('table1', 'fig2', 'fig5', 'fig6', 'fig7', 'fig8', 'fig9', 'fig10')


@pytest.fixture(scope='module')
def out(tmp_path_factory):
    directory = tmp_path_factory.mktemp('reproduce')
    assert main(['reproduce', 'all', '--quick', '--quiet', '--out', str(directory)]) == 0
    return directory


def _rows(path):
    with open(path, newline='') as handle:
        return list(csv.DictReader(handle))


def _interp_loglog(xs, ys, x):
    order = np.argsort(xs)
    return math.exp(np.interp(math.log(x), np.log(np.asarray(xs)[order]),
                              np.log(np.asarray(ys)[order])))


def test_files_and_pngs(out):
    for name in FIGURES:
        path = out / f'{name}.png'
        assert path.read_bytes()[:8] == PNG_SIGNATURE, name
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            assert image.size[0] > 300 and image.size[1] > 200
    for name in TABLES:
        assert (out / f'{name}.csv').stat().st_size > 0
        assert (out / f'{name}.md').read_text().startswith('# ')
    assert (out / 'summary_all.json').is_file()


def test_csv_columns(out):
    offline = {'model', 'grid', 'samples', 'mean_mm', 'mean_mm_seed_std', 'q95_mm',
               'q95_mm_seed_std', 'std_mm', 'peak_traced_mb'}
    for name in ('fig2', 'fig6'):
        assert offline <= set(_rows(out / f'{name}.csv')[0])
    assert {'model', 'samples', 'q95_mm', 'q95_mm_seed_std'} <= set(_rows(out / 'fig5.csv')[0])
    for name in ('fig7', 'fig8', 'fig9'):
        rows = _rows(out / f'{name}.csv')
        assert {'run', 'samples_seen', 'mean_mm', 'mean_mm_seed_std', 'seeds'} <= set(rows[0])
        assert rows[0]['samples_seen'] == '0'
    assert {'precision_mm', 'n_s', 'n_d', 'ratio', 'paper_n_s', 'paper_n_d',
            'paper_ratio'} <= set(_rows(out / 'table1.csv')[0])
    assert {'model', 'samples', 'components', 'mean_mm'} <= set(_rows(out / 'fig10.csv')[0])


@pytest.mark.parametrize('name', ['fig2', 'fig6'])
def test_decomposition_beats_single_at_equal_samples(name, out):
    rows = _rows(out / f'{name}.csv')
    single = [(float(r['samples']), float(r['mean_mm'])) for r in rows if r['model'] == 'single']
    decomp = [(float(r['samples']), float(r['mean_mm'])) for r in rows
              if r['model'] == 'decomposition']
    xs, ys = zip(*single)
    checked = 0
    for samples, error in decomp:
        if 10 <= samples <= max(xs):
            assert error < _interp_loglog(xs, ys, samples), (name, samples)
            checked += 1
    assert checked >= 3


def _final(path, run):
    rows = [r for r in _rows(path) if r['run'] == run]
    return float(rows[-1]['mean_mm']), float(rows[0]['mean_mm'])


def test_online_directions(out):
    for name in ('fig7', 'fig9'):
        decomp, start = _final(out / f'{name}.csv', 'decomposition')
        single, _ = _final(out / f'{name}.csv', 'single')
        assert decomp < single < start * 1.01, name
    n2, start = _final(out / 'fig8.csv', 'n2_only')
    n1, _ = _final(out / 'fig8.csv', 'n1_only')
    assert n2 < 0.5 * n1 and n2 < 0.2 * start


def test_table1_ratio_near_two(out):
    ratios = [float(r['ratio']) for r in _rows(out / 'table1.csv')
              if r['ratio'] and r['metric'] == 'mean_mm']
    assert len(ratios) >= 3
    assert 1.5 < float(np.median(ratios)) < 2.6
