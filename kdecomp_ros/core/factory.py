"""Build decompositions from the user-facing settings (learner type, chains, grid, ...)."""

from typing import Optional, Sequence, Union

import numpy as np

from .decomposition import Decomposition, split_chains
from .gmm import GMMLearner
from .psom import PSOM
from .trig import TrigLearner

__all__ = ['LEARNER_TYPES', 'learner_class', 'make_decomposition', 'parse_grid']

_LEARNERS = {'psom': PSOM, 'gmm': GMMLearner, 'trig': TrigLearner}
LEARNER_TYPES = tuple(_LEARNERS)


def learner_class(kind: str):
    """Return the class implementing learner type `kind`."""
    try:
        return _LEARNERS[kind]
    except KeyError:
        raise ValueError(f'unknown learner {kind!r}; choose from {", ".join(_LEARNERS)}') from None


def parse_grid(grid: Union[int, str, Sequence[int]], n: int) -> list:
    """Nodes per joint from an int, a comma list ('5,5,4') or a sequence; one per joint."""
    if isinstance(grid, str):
        try:
            values = [int(v) for v in grid.split(',')]
        except ValueError:
            raise ValueError(
                f'grid must be an int or a comma list of ints, got {grid!r}') from None
    elif isinstance(grid, (int, np.integer)):
        values = [int(grid)]
    else:
        values = [int(v) for v in grid]
    if len(values) == 1:
        values = values * n
    if len(values) != n:
        raise ValueError(f'grid needs 1 or {n} values, got {len(values)}')
    if any(v < 1 for v in values):
        raise ValueError(f'grid values must be >= 1, got {values}')
    return values


def make_decomposition(kind: str, joint_names: Sequence[str], lower: Sequence[float],
                       upper: Sequence[float], grid, chains: int = 2,
                       split: Optional[Sequence[int]] = None, spacing: Optional[str] = None,
                       reference: Optional[Sequence[float]] = None, variant: str = 'K',
                       **options) -> Decomposition:
    """
    Build an untrained decomposition: `chains` chains by the ceil rule, or a `split`.

    The reference configuration defaults to the middle of every joint range.  `options`
    go to the learner (e.g. `components` and `seed` for gmm).
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    n = len(lower)
    sizes = list(split) if split is not None else split_chains(n, chains)
    grid = parse_grid(grid, n)
    cls = learner_class(kind)
    if spacing is not None:
        options['spacing'] = spacing
    learners = []
    start = 0
    for size in sizes:
        block = slice(start, start + size)
        learners.append(cls(lower[block], upper[block], grid[block], **options))
        start += size
    if reference is None:
        reference = (lower + upper) / 2.0
    return Decomposition(learners, reference, joint_names, variant=variant)
