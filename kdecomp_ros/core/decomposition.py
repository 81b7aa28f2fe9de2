"""
The kinematics decomposition: a chain split into d subchains, each learned separately.

With the K form of Section II, chain 1 learns K1(zeta) = K(zeta, ref) and every later
chain j learns K(ref)^-1 K(ref with chain j varied); with the L form of footnote 2 the
roles are mirrored (the last chain learns K(ref with it varied), earlier chains learn
K(ref with chain j varied) K(ref)^-1).  Either way the forward kinematics is the product
N1(q1) N2(q2) ... Nd(qd) of the orthonormalised chain outputs (eq. 8), and its Jacobian is
eq. 12: each partial derivative replaces one factor by that factor's derivative.
"""

import math
from typing import List, Sequence

import numpy as np

from .learner import unflatten_poses
from .se3 import gram_schmidt, gram_schmidt_tangent, rigid_product, rigid_product_partials

__all__ = ['compose', 'Decomposition', 'VARIANTS', 'parse_split', 'split_chains']

VARIANTS = ('K', 'L')
# Up to this many configurations `predict` and `chain_outputs` take the chains'
# `output_one` row by row: the batch path's NumPy calls cost more below (paper5 PSOM grid 5,
# 2 configurations: 170 -> 77 us; 4: equal).
FEW = 3


def split_chains(n: int, d: int) -> List[int]:
    """
    Chain lengths for n joints in d chains by the recursive ceil rule of Section II.

    The first chain takes ceil(n/d) joints and the rest is split again into d - 1 chains,
    so the longest chain has ceil(n/d) joints (paper12, d=3 -> 4, 4, 4; paper5, d=2 -> 3, 2).
    """
    if not 1 <= d <= n:
        raise ValueError(f'cannot split {n} joints into {d} chains')
    sizes = []
    while d > 1:
        head = math.ceil(n / d)
        sizes.append(head)
        n, d = n - head, d - 1
    return sizes + [n]


def parse_split(text: str, n: int) -> List[int]:
    """Parse an explicit split such as '3,2' and check it covers all n joints."""
    try:
        sizes = [int(s) for s in text.split(',')]
    except ValueError:
        raise ValueError(f'split must be a comma list of chain lengths, got {text!r}') from None
    if any(s < 1 for s in sizes) or sum(sizes) != n:
        raise ValueError(f'split {text!r} must be positive lengths adding up to {n}')
    return sizes


class Decomposition:
    """d chain learners over adjacent joint blocks, composed as N1 ... Nd."""

    def __init__(self, chains: Sequence, reference: Sequence[float], joint_names: Sequence[str],
                 variant: str = 'K'):
        if variant not in VARIANTS:
            raise ValueError(f'variant must be one of {VARIANTS}, got {variant!r}')
        self.chains = list(chains)
        self.sizes = [c.n_inputs for c in self.chains]
        self.reference = np.asarray(reference, dtype=float)
        self.joint_names = list(joint_names)
        self.variant = variant
        if len(self.reference) != sum(self.sizes) or len(self.joint_names) != sum(self.sizes):
            raise ValueError('reference and joint names need one entry per joint')
        bounds = np.cumsum([0] + self.sizes)
        self.slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        # The joint ranges of the whole chain, once: like the slices, they are the chains'
        # (fixed at construction), and the learner checks every joint state against them.
        # Read-only, as every caller shares them.
        self.lower = np.concatenate([c.lower for c in self.chains])
        self.upper = np.concatenate([c.upper for c in self.chains])
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        self._outputs_one = all(hasattr(c, 'jet_one') for c in self.chains)

    @property
    def n_joints(self) -> int:
        """Return the number of joints of the whole chain."""
        return sum(self.sizes)

    @property
    def d(self) -> int:
        """Return the number of chains."""
        return len(self.chains)

    @property
    def kind(self) -> str:
        """Return the learner type of the chains."""
        return self.chains[0].kind

    def chain_outputs(self, q: np.ndarray) -> List[np.ndarray]:
        """
        Return the orthonormalised outputs N_j(q_j), each (N, 4, 4).

        The raw outputs are orthonormalised in one stacked call: for the one configuration
        of a joint state, Gram-Schmidt's numpy call overhead then comes once, not d times.
        Up to FEW configurations the raw outputs are the chains' `output_one`.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if 0 < len(q) <= FEW and self._outputs_one:
            raw = unflatten_poses(np.array([[c.output_one(row[s]) for row in q]
                                            for c, s in zip(self.chains, self.slices)]))
        else:
            raw = np.stack([c.predict(q[:, s]) for c, s in zip(self.chains, self.slices)])
        return list(gram_schmidt(raw))

    def predict(self, q: np.ndarray) -> np.ndarray:
        """
        Learned forward kinematics (N, 4, 4) = N1(q1) ... Nd(qd) (eq. 8).

        One configuration (a joint state's answer; up to FEW) goes through the chains'
        `output_one` and se3.rigid_product, in Python floats where NumPy's per-call cost on
        4x4 arrays would be most of the time (paper5 PSOM grid 5: 66 -> 35 us, trig 3: 112
        -> 24 us).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if 0 < len(q) <= FEW and self._outputs_one:
            try:
                return np.array([rigid_product([c.output_one(row[s])
                                                for c, s in zip(self.chains, self.slices)])
                                 for row in q])
            except ZeroDivisionError:
                pass                # a zero column: the batch path's inf / nan
        return compose(self.chain_outputs(q))

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """
        Partial derivatives of `predict`, (N, n, 4, 4), by eq. 12.

        The derivative of each orthonormalised factor includes the Gram-Schmidt step, so
        this is the exact derivative of the composed model.  One configuration (a learning
        step's) takes the chains' `jet_one` and se3.rigid_product_partials, as `predict`
        does (paper5 PSOM grid 5: 393 -> 137 us, trig 3: 431 -> 66 us).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if len(q) == 1 and self._outputs_one:
            try:                # one configuration (a learning step) in Python floats
                return rigid_product_partials([c.jet_one(q[0, s])
                                               for c, s in zip(self.chains, self.slices)])[None]
            except ZeroDivisionError:
                pass
        raw = [c.predict(q[:, s]) for c, s in zip(self.chains, self.slices)]
        outs = [gram_schmidt(r) for r in raw]
        eye = np.broadcast_to(np.eye(4), outs[0].shape)
        before = [eye]
        for out in outs[:-1]:
            before.append(before[-1] @ out)
        after = [eye]
        for out in outs[:0:-1]:
            after.append(out @ after[-1])
        after = after[::-1]
        parts = []
        for j, (c, s) in enumerate(zip(self.chains, self.slices)):
            dN = gram_schmidt_tangent(raw[j][:, None], c.derivative(q[:, s]))
            parts.append(before[j][:, None] @ dN @ after[j][:, None])
        return np.concatenate(parts, axis=1)


def compose(factors: List[np.ndarray]) -> np.ndarray:
    """Return the product N1 ... Nd of chain outputs (batches of 4x4 transforms)."""
    out = factors[0]
    for f in factors[1:]:
        out = out @ f
    return out
