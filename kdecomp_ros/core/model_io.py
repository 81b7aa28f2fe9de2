"""
Model files: a learned decomposition as a NumPy .npz archive, never pickled.

The archive holds a magic string, a format version, the joint names and ranges, the chain
split, the reference configuration and every chain's arrays (`chain<j>/<name>`).  Writes
are atomic (temporary file in the same directory, fsync, rename), so a reader, or a crash
mid-write, only ever sees the previous or the new complete file.
"""

import os
from pathlib import Path
import tempfile
import zipfile

import numpy as np

from .decomposition import Decomposition
from .factory import learner_class
from ..errors import UserInputError

__all__ = ['FORMAT_VERSION', 'MAGIC', 'ModelFileError', 'load_model', 'save_model']

MAGIC = 'kdecomp_ros model'
FORMAT_VERSION = 1


class ModelFileError(UserInputError):
    """A model file that is not ours, torn, of another version, or inconsistent."""


def _arrays(decomp: Decomposition) -> dict:
    out = {
        'magic': np.array(MAGIC), 'format_version': np.array(FORMAT_VERSION),
        'learner_type': np.array(decomp.kind), 'variant': np.array(decomp.variant),
        'joint_names': np.array(decomp.joint_names), 'lower': decomp.lower,
        'upper': decomp.upper, 'chain_sizes': np.array(decomp.sizes),
        'reference': decomp.reference,
    }
    for j, chain in enumerate(decomp.chains):
        for key, value in chain.to_arrays().items():
            out[f'chain{j}/{key}'] = np.asarray(value)
    return out


def save_model(path, decomp: Decomposition) -> None:
    """Write the model atomically: the old file stays until the new one is complete."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
    try:
        with os.fdopen(fd, 'wb') as f:
            np.savez(f, **_arrays(decomp))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def _read(path: Path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {key: archive[key] for key in archive.files}
    except FileNotFoundError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ModelFileError(f'{path}: not a readable kdecomp_ros model ({exc})') from None


def load_model(path) -> Decomposition:
    """Read a model file; any problem is a ModelFileError that says what is wrong."""
    path = Path(path)
    data = _read(path)
    if 'magic' not in data or str(data['magic']) != MAGIC:
        raise ModelFileError(f'{path}: not a kdecomp_ros model file')
    try:
        version = int(data.get('format_version', -1))
    except (ValueError, TypeError, OverflowError):
        version = -1
    if version != FORMAT_VERSION:
        raise ModelFileError(f'{path}: model format version {version}, '
                             f'this build reads version {FORMAT_VERSION}')
    try:
        names = [str(n) for n in data['joint_names']]
        sizes = [int(s) for s in data['chain_sizes']]
        reference = np.asarray(data['reference'], dtype=float)
        cls = learner_class(str(data['learner_type']))
        chains = []
        for j in range(len(sizes)):
            prefix = f'chain{j}/'
            arrays = {k[len(prefix):]: v for k, v in data.items() if k.startswith(prefix)}
            chain = cls.from_arrays(arrays)
            if chain.n_inputs != sizes[j]:
                raise ValueError(f'chain {j} has {chain.n_inputs} joints, expected {sizes[j]}')
            chains.append(chain)
        decomp = Decomposition(chains, reference, names, variant=str(data['variant']))
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise ModelFileError(f'{path}: inconsistent model file ({exc})') from None
    for key in ('lower', 'upper'):
        try:
            limits = np.asarray(data[key], dtype=float)
        except (KeyError, ValueError, TypeError) as exc:
            raise ModelFileError(f'{path}: inconsistent model file ({key}: {exc})') from None
        if limits.shape != decomp.lower.shape or not np.allclose(getattr(decomp, key), limits):
            raise ModelFileError(f'{path}: {key} joint limits disagree with the chains')
    values = [decomp.reference] + [np.asarray(v) for k, v in data.items()
                                   if k.startswith('chain') and np.asarray(v).dtype.kind == 'f']
    if not all(np.all(np.isfinite(v)) for v in values):
        raise ModelFileError(f'{path}: model holds non-finite numbers')
    return decomp
