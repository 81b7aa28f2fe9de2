"""Model files: round trip, atomic writes, and clear errors for files that are not ours."""

import io
import pickle
import zipfile

from kdecomp_ros.core import model_io
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import load_model, ModelFileError, save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
import numpy as np
import pytest


@pytest.fixture(scope='module', params=['psom', 'gmm'])
def model(request):
    robot = load_robot('paper5')
    decomp = make_decomposition(request.param, robot.joint_names, robot.lower, robot.upper, 3,
                                split=[2, 3])
    fit_offline(decomp, SimulatedArm(robot))
    return robot, decomp


def test_round_trip_keeps_predictions_and_metadata(tmp_path, model):
    robot, decomp = model
    path = tmp_path / 'model.npz'
    save_model(path, decomp)
    loaded = load_model(path)
    q = robot.random_configurations(50, np.random.default_rng(0))
    assert np.array_equal(loaded.predict(q), decomp.predict(q))
    assert loaded.joint_names == robot.joint_names
    assert loaded.sizes == [2, 3]
    assert np.array_equal(loaded.lower, robot.lower)
    assert loaded.kind == decomp.kind
    assert [p.name for p in tmp_path.iterdir()] == ['model.npz']    # no temp file left


def test_failed_write_keeps_the_previous_file(tmp_path, model, monkeypatch):
    _, decomp = model
    path = tmp_path / 'model.npz'
    save_model(path, decomp)
    original = path.read_bytes()

    def broken_savez(f, **arrays):
        f.write(b'partial')
        raise OSError('disk full')

    monkeypatch.setattr(model_io.np, 'savez', broken_savez)
    with pytest.raises(OSError, match='disk full'):
        save_model(path, decomp)
    assert path.read_bytes() == original
    assert [p.name for p in tmp_path.iterdir()] == ['model.npz']


def test_truncated_file_is_refused(tmp_path, model):
    _, decomp = model
    path = tmp_path / 'model.npz'
    save_model(path, decomp)
    data = path.read_bytes()
    for cut in (0, 10, len(data) // 2, len(data) - 5):
        path.write_bytes(data[:cut])
        with pytest.raises(ModelFileError):
            load_model(path)


def _rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files}
    arrays.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del arrays[key]
    np.savez(path, **arrays)


@pytest.mark.parametrize('changes, message', [
    ({'magic': np.array('something else')}, 'not a kdecomp_ros model'),
    ({'magic': None}, 'not a kdecomp_ros model'),
    ({'format_version': np.array(99)}, 'version 99'),
    ({'chain_sizes': np.array([3, 2])}, 'inconsistent'),
    ({'learner_type': np.array('lstm')}, 'inconsistent'),
    ({'chain0/weights': np.zeros((2, 2))}, 'inconsistent'),
    ({'reference': np.array([np.nan, 0, 0, 0, 0])}, 'non-finite'),
])
def test_wrong_content_is_refused_with_the_reason(tmp_path, changes, message):
    robot = load_robot('paper5')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 3,
                                split=[2, 3])
    fit_offline(decomp, SimulatedArm(robot))
    path = tmp_path / 'model.npz'
    save_model(path, decomp)
    _rewrite(path, **changes)
    with pytest.raises(ModelFileError, match=message):
        load_model(path)


def test_files_that_are_not_npz_or_carry_pickles_are_refused(tmp_path):
    text = tmp_path / 'notes.npz'
    text.write_text('hello')
    with pytest.raises(ModelFileError):
        load_model(text)
    # An object array is stored as a pickle; loading must refuse, never unpickle it.
    pickled = tmp_path / 'pickled.npz'
    buffer = io.BytesIO()
    np.save(buffer, np.array([{'evil': 1}], dtype=object), allow_pickle=True)
    with zipfile.ZipFile(pickled, 'w') as zf:
        zf.writestr('magic.npy', buffer.getvalue())
    with pytest.raises(ModelFileError):
        load_model(pickled)
    raw = tmp_path / 'raw.npz'
    raw.write_bytes(pickle.dumps({'magic': 'kdecomp_ros model'}))
    with pytest.raises(ModelFileError):
        load_model(raw)
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / 'missing.npz')
