"""
The order in which the offline phase visits a chain's training inputs.

Visiting a grid in lexicographic order makes the last axis jump back across its whole range
at the end of every row: on a real arm each such move takes the full range over the joint's
speed.  The serpentine (boustrophedon) order reverses an axis whenever the targets before
it along the axes before it are odd in number (the rank of the prefix in its own serpentine
is odd), so on a full grid consecutive targets differ by one grid step along one axis.
"""

import numpy as np

__all__ = ['serpentine_order']


def serpentine_order(inputs: np.ndarray) -> np.ndarray:
    """
    Return the visiting order (indices into inputs (M, k)) of a serpentine over its values.

    Each column's distinct values are its grid levels; the first column varies slowest.
    Inputs that are not a full grid are still ordered (a permutation of all rows): the rule
    only uses each row's levels.
    """
    inputs = np.asarray(inputs, dtype=float)
    if inputs.ndim != 2 or len(inputs) == 0:
        raise ValueError(f'training inputs must be a non-empty (M, k) array, got shape '
                         f'{inputs.shape}')
    levels = []
    for column in inputs.T:
        values, index = np.unique(column, return_inverse=True)
        levels.append((index.reshape(-1), len(values)))
    keys = []
    rank = np.zeros(len(inputs), dtype=int)          # parity of the prefix's rank
    for index, count in levels:
        key = np.where(rank % 2 == 1, count - 1 - index, index)
        keys.append(key)
        rank = (rank * count + key) % 2
    return np.lexsort(keys[::-1])
