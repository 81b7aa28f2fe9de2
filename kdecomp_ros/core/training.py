"""
Training schemes of Section IV, generalised to d chains.

* `fit_offline`: Algorithms 1 and 2.  Each chain in turn is swept over its training inputs
  while every other joint stays at the reference configuration; the poses observed are
  turned into that chain's targets.  One pose at the reference is needed and is reused
  from a sweep when the reference is one of its inputs.  A sweep is visited in serpentine
  order (core.grid_order), so a real arm never crosses a whole joint range between poses.
* `learn_sample`: one step of Algorithm 3 (concurrent learning) or of its N2-only / N1-only
  restrictions, from a single (q, pose) sample of a stream.

Both talk only to an `Arm` or to samples, so the experiments and the learner node share them.
"""

from dataclasses import dataclass, field
from typing import Callable, List, Optional, Sequence

import numpy as np

from .arm import Arm
from .decomposition import compose, Decomposition
from .grid_order import serpentine_order
from .se3 import invert

__all__ = ['MODES', 'OfflineReport', 'chain_targets', 'default_rates', 'fit_offline',
           'learn_sample', 'learning_chains']

MODES = ('concurrent', 'n2_only', 'n1_only', 'frozen')


@dataclass
class OfflineReport:
    """How many poses the offline phase observed, per chain and for the reference."""

    samples_per_chain: List[int] = field(default_factory=list)
    reference_samples: int = 0

    @property
    def samples(self) -> int:
        """All observed poses, counted honestly."""
        return sum(self.samples_per_chain) + self.reference_samples


def _sweep(decomp: Decomposition, j: int) -> np.ndarray:
    """Full configurations of chain j's sweep: its training inputs, the rest at reference."""
    inputs = decomp.chains[j].training_inputs()
    q = np.tile(decomp.reference, (len(inputs), 1))
    q[:, decomp.slices[j]] = inputs
    return q


def fit_offline(decomp: Decomposition, arm: Arm,
                rest_sampler: Optional[Callable[[int], np.ndarray]] = None) -> OfflineReport:
    """
    Algorithms 1-2 for d chains; returns the honest sample count.

    With `rest_sampler` (K form only), the chains before chain j > 1 are not held at the
    reference: rest_sampler(m) returns m full configurations whose leading joints are used
    instead, and the target becomes (N1 ... N_{j-1})^-1 T_i with the chains learned so far
    (the Algorithm-2 variant for when zeta must change with every sample).
    """
    if rest_sampler is not None and decomp.variant != 'K':
        raise ValueError('rest_sampler needs the K form of the decomposition')
    report = OfflineReport()
    sweeps = [_sweep(decomp, j) for j in range(decomp.d)]
    ref_pose = None
    order = range(decomp.d) if decomp.variant == 'K' else range(decomp.d - 1, -1, -1)
    for j in order:
        q = sweeps[j]
        varied = rest_sampler is not None and j > 0
        if varied:
            start = decomp.slices[j].start
            q = q.copy()
            q[:, :start] = np.atleast_2d(rest_sampler(len(q)))[:, :start]
        # Serpentine visiting order (short moves on a real arm); poses back in q's order.
        visit = serpentine_order(q[:, decomp.slices[j]])
        T = np.empty((len(q), 4, 4))
        T[visit] = arm.observe(q[visit])
        report.samples_per_chain.append(len(q))
        if not varied:
            at_ref = np.flatnonzero(np.all(q == decomp.reference, axis=1))
            if ref_pose is None and len(at_ref):
                ref_pose = T[at_ref[0]]
        first = j == order[0]
        if first:
            target = T
        else:
            if ref_pose is None and not varied:
                ref_pose = arm.observe(decomp.reference[None])[0]
                report.reference_samples += 1
            if varied:
                head = compose(decomp.chain_outputs(q)[:j])
                target = invert(head) @ T
            elif decomp.variant == 'K':
                target = invert(ref_pose) @ T
            else:
                target = T @ invert(ref_pose)
        decomp.chains[j].fit(sweeps[j][:, decomp.slices[j]], target)
    if decomp.variant == 'L':
        report.samples_per_chain.reverse()
    return report


def default_rates(mode: str, d: int) -> List[float]:
    """
    Per-chain learning rates: the learning chains share the error equally.

    Concurrent learning gives each of the d chains 1/d (the paper's 0.5/0.5), so together
    they cancel the error of the presented sample without reverting its sign (Section IV-2);
    N2-only and N1-only give their one learning chain rate 1.
    """
    learning = learning_chains(mode, d)
    return [1.0 / len(learning) if j in learning else 0.0 for j in range(d)]


def learning_chains(mode: str, d: int) -> List[int]:
    """Which chains learn in `mode`: N1 is the first chain, N2 the last one."""
    if mode not in MODES:
        raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
    return {'concurrent': list(range(d)), 'n2_only': [d - 1], 'n1_only': [0],
            'frozen': []}[mode]


def chain_targets(decomp: Decomposition, q: np.ndarray, T: np.ndarray,
                  outputs: Optional[List[np.ndarray]] = None) -> List[np.ndarray]:
    """
    Algorithm 3, line 3, for d chains: target_j = (N_<j)^-1 T (N_>j)^-1, each (4, 4).

    Uses the orthonormalised outputs, so the inverses are those of rigid transforms.
    """
    if outputs is None:
        outputs = [o[0] for o in decomp.chain_outputs(np.asarray(q)[None])]
    d = len(outputs)
    eye = np.eye(4)
    before, after = [eye], [eye]
    for j in range(d - 1):
        before.append(before[-1] @ outputs[j])
        after.append(outputs[d - 1 - j] @ after[-1])
    after.reverse()
    return [invert(before[j]) @ T @ invert(after[j]) for j in range(d)]


def learn_sample(decomp: Decomposition, q: np.ndarray, T: np.ndarray, mode: str = 'concurrent',
                 rates: Optional[Sequence[float]] = None,
                 outputs: Optional[List[np.ndarray]] = None) -> None:
    """
    One online step: all targets are computed before any chain is updated (Algorithm 3).

    `outputs` may pass the orthonormalised chain outputs at q, each (4, 4), when the caller
    has just computed them with the current model (the learner node predicts every joint
    state before learning from it).
    """
    chains = learning_chains(mode, decomp.d)
    if not chains:
        return
    rates = default_rates(mode, decomp.d) if rates is None else rates
    q = np.asarray(q, dtype=float)
    targets = chain_targets(decomp, q, T, outputs)
    for j in chains:
        decomp.chains[j].learn(q[decomp.slices[j]], targets[j], rates[j])
