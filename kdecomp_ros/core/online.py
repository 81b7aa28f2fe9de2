"""
Online learning that survives real robot motion: Kalman or replayed steps, with guards.

Algorithm 3 presents each sample once and moves every learning chain towards its target by
normalised LMS.  On i.i.d. samples that converges; on a trajectory (consecutive samples a
few mrad apart, one segment a line through joint space) each step re-fits the same small
region and bends the rest of the map (paper5, tool +0.1 m, n2_only: 70 mm after 10,000
trajectory samples), and the trig RLS winds up to 1e39.  Here:

* One learning chain (n2_only, n1_only): a Kalman step.  Given the other chains, chain j's
  raw output at q is linear in its weights, y = h(q)^T W (PSOM: the Lagrange tensor basis,
  trig: the (1, cos, sin) features), so its target (Algorithm 3, line 3) is a linear
  measurement of W.  The prior is the current model with covariance P (shared by the 12
  outputs): directions a trajectory does not excite keep their values, samples along one
  segment are averaged instead of re-fitted.  k = P h / (h^T P h + r), r = noise_std^2,
  W += rate k e^T, P -= k h^T P.  (Same case: 0.24 mm.)
* Bounded covariance: after each step P <- (1 - a) P + a P0, with P0 = prior_std^2 / E|h|^2 I
  the covariance after a reset: P <= P0 always (no wind-up) and P >= a P0 (it never
  freezes); a is set so that a steady filter averages about `memory` samples.
* Revolute prior: a PSOM chain's Lagrange basis is local, so with P0 ~ I a trajectory
  corrects the map only near where the arm went, and the regions it missed keep the whole
  deformation (paper8 PSOM, tool +0.1 m, n2_only, 10,000 trajectory samples: 35 mm; a
  least-squares fit of the same samples: 26 mm).  The forward kinematics of revolute
  joints is a sum of products of (1, cos q_i, sin q_i), and so is any change of it that a
  tool, an encoder offset or another link length makes: P0 also holds `revolute_prior`
  times the covariance of such corrections at the PSOM's nodes (revolute_span), their
  global shape, so what a segment teaches spreads along the whole map (7.8 mm; the plain
  prior beside it still learns what the span cannot hold, so i.i.d. samples lose nothing).
  More spread helps there (revolute_prior 100: 2.5 mm) but spreads a chain's misfit as
  far when it cannot express the deformation (paper5, n1_only after the tool: 1090 mm
  against 423 without it), so the span may hold what the trig learner's prior may.
* Deformation layer: a small Kalman filter of the rigid transforms at the learning
  chains' ends, their joints' offsets and the samples' lag (core.deformation_layer) takes
  each sample first, every increment baked into the weights at once.  A tool, an encoder
  offset or a moved base is a handful of numbers that, learned along one segment, is
  right everywhere.  The weights learn only after a shift that the layer leaves
  unexplained (the residuals still above the outlier limit 2 x `shift_run` samples after
  it, `unexplained_shifts`): learning them on a trajectory fits its noise into the map
  (ur5 trig, intact, n2_only, +4 ms, 10,000 trajectory samples: 0.0054 mm with the layer
  alone).  Tool +0.1 m, n2_only, trig, 10,000 trajectory samples: paper5 0.0087 -> 0.0060
  mm, ur5 0.049 -> 0.0045, puma560 0.038 -> 0.0075, paper8 0.226 -> 0.0133; joint states
  4 ms late, ur5 0.084 -> 0.0047 (docs/LEARNERS.md, phase 9).  Concurrent learning too
  (phase 10): encoders +5 deg, paper5, trig 0.69 -> 0.015 mm.  There a fresh model's
  layer, with every place and joint, is trusted ten times tighter than the weights, so
  that it does not fit the offline fit's interpolation error along the first segments
  (paper5 PSOM, intact: 1.37x the offline error after 1,000 samples trusted to
  noise_std); a drift, residuals persistently above the noise the filter assumes but
  under the shift limit, opens it to their level (`drifts`).  So do a switch of mode (the
  layer fitted with other chains' numbers held) and, in concurrent learning, each new
  region after a shift: the layer is then too sure of what it fitted (paper5, encoders +10
  deg, 100 n2_only samples then concurrent, 4,000 in all: PSOM 14.5 -> 3.1 mm, trig 0.034;
  benchmarks/mode_switch.py).  A shift drops the trust in
  the model for concurrent steps after it, as when the weights open: a deformation the
  layer held near where the arm was, but cannot hold (an encoder shift in N1 under n2_only
  for 100 samples, then concurrent learning), otherwise stalled at 38 mm (2.9 mm so, 3.3
  without the layer).  The layer keeps to the directions of its numbers that change the
  robot (DeformationLayer.free_directions): a chain's end joint's offset and a rotation
  about its axis there are one thing to a robot, told apart only by a PSOM's
  interpolation error, which a trajectory then fitted into them (ur5 PSOM, 8 nodes per
  joint, encoders +5 deg, concurrent, 10,000 samples: 2.37 -> 0.817 mm; i.i.d. 0.774).
* Several chains' weights at once (concurrent, once a shift opened them, or without the
  layer): the problem is bilinear, a chain's covariance built
  while the other chains had other values goes stale, and Kalman steps (joint or per chain)
  diverged on trajectories in every variant tried.  Algorithm 3's normalised LMS (rates
  1/d) is stable on i.i.d. samples, so it is kept and fed i.i.d.-like samples: each sample
  joins a workspace-balanced replay memory (core.replay) and `replay` random cells of it
  are learned per sample.  Chains above 1000 weights (a single 5^5 PSOM) take this path too:
  the O(p^2) Kalman step is too slow for them.
* Joint refit (concurrent): every `refit_every` samples the learning chains are refitted
  together to the memory (at most `refit_samples` of it).  Two chains small enough
  (<= 2400 weights in all: paper5 PSOM and trig) take one Gauss-Newton step on the
  product of the raw chain outputs over both chains' weights at once
  (core.joint_refit.gauss_newton_refit); larger ones alternating least squares.  The
  ridge pulls towards an *anchor*, the
  model when the memory began (moved on every replay_age / 2 samples, before the memory
  forgets the samples since the anchor), not the current weights: refitting the same
  memory again and again then converges to one regularised solution instead of creeping
  towards the memory's plain least squares, whose noise the barely excited directions
  amplify (paper5 trig, intact, concurrent, noise, 10,000 trajectory samples: 0.98 ->
  0.2 mm).  The ridge is refit_ridge E|h|^2 (the trust in a fresh model: 64, so that
  noise the memory barely averages out does not move an intact model, paper5 trig
  intact: 0.18 -> 0.075 mm), `shift_ridge` times that right after a persistent shift
  (0.01 E|h|^2): adaptation is fast, the adapted model becomes the anchor and the trust
  doubles at every move of the anchor.  A PSOM chain is also pulled by its curvature, so
  that the correction learned where the arm went is carried smoothly to where it has
  not been (its Lagrange basis is local: pulled towards the old model alone, the regions
  a trajectory missed keep the old error; paper5, encoders +5 deg: 7.7 -> 1.2 mm).
  Rows are weighted by the samples' precisions (below) relative to their mean, and a
  cell keeps a weightier older sample over a newer one (core.replay), so the poses taken
  at rest carry the fit when the joint states are a few ms off.
* Fixed gauge: concurrent learning can only determine N1 C^-1 and C N2 (Appendix A); after
  each concurrent step the constant C = N_j(reference) of every chain that is the identity
  at the reference in the decomposition's form is moved into its neighbour, so C cannot
  drift.  The anchor is re-expressed in the new gauge too.
* Guards: the residual of the composed model at the sample is compared with the median of
  the recent accepted residuals.  A sample `outlier_factor` times above it (and above
  `outlier_floor`) is refused; `shift_run` such samples in a row are a persistent shift (a
  deformation): accepted, and P and the replay memory are reset so that adaptation runs at
  full speed at once.  For one anchor period (replay_age / 2 samples) after a shift, such a
  run is not another shift but a region not yet adapted (a trajectory keeps entering
  them): it is learned, counted in `new_regions`; unless its first residual jumped, rising
  at once by more than the motion since the sample before can make as the model or the
  tracker saw it, which is a new deformation or a stray source's joints, and a shift
  (`_JUMP_FACTOR`).  A fresh model (after `reset`) is
  trusted to noise_std, and until the residual history fills only `outlier_floor` is
  tested, so a deformation present from the first sample is such a shift too, while small
  errors are averaged, not re-fitted.
* Shift probation: a run of wrong pairs (a second joint_states source, a tracker that
  swapped markers) looks like a shift too, and learning it at full speed wrecked the model
  for good (benchmarks/wrong_pairs.py: 20 such pairs in 2,000 trajectory samples,
  0.039 -> 705 mm trig, 0.21 -> 256 mm PSOM, n2_only).  For `probation` samples after a
  shift the model before it is kept and scored on the incoming samples; when it explains
  the second half of them about as well as the samples before the shift (median residual
  within `_REVERT_FACTOR`), the stream agrees with it again and it is restored with its
  history (`shifts_reverted`).  A shift within the probation (the burst's end: the joints
  teleport back) keeps the first one's model on it.
* Do no harm: after the probation, every `_HARM_EVERY` samples the adapted model and the
  model before the shift are compared on the samples since (one per cell of joint space);
  where the one before has the smaller median residual (the 12 pose numbers' norm, as the
  screen's: n1_only fakes a tool by turning the flange), the learning chains cannot take
  the deformation, the one before is put back and they learn nothing more until a shift
  or a switch of mode (`adaptations_reverted`, `held_unlearnable`; `learning_held` while
  so).  ur5 PSOM, tool +0.1 m, n1_only, +4 ms, 10,000 trajectory samples: worst 247 ->
  100 mm, final 104 -> 100 (docs/LEARNERS.md, phase 18).
* Moving samples: a timing error of tau sample periods makes a pose error of about tau
  times the model's step over a sample period, so the Kalman noise grows with it (capped
  at 100x).  With stamps the step is the one to the neighbour the lag is undone with: to
  the sample before, it weighed a sample where a joint starts most, where the velocity
  after it tells the lag least (paper8 trig, intact, +4 ms, noise-free: 3.67 ms).  tau^2
  is estimated from the residuals (core.moving_noise), at most `stamp_periods`^2: a fixed
  tau of 1 weighed the samples at rest up to 100x above the moving ones even when the
  stamps were right (paper8 trig, tool +0.1 m, n2_only, 10,000 trajectory samples: 1.62
  mm; estimated: 0.226, a least-squares fit of them 0.204).  Where the velocity changes
  (`turn`, from the stamps' neighbours on both sides), the lag in use adds up to |turn|
  lag of pose error that undoing v lag leaves (same case, +4 ms: 0.997 -> 0.707 mm).  The
  concurrent path weighs its replayed steps and refit rows by the precision of tau =
  `stamp_periods` (its memory keeps a cell's weightier sample, the one taken at rest,
  which weighed alike it lost).
* Residual lag: given the joints' velocity at each sample, or the samples' stamps, the lag
  of the joint states behind the poses that the pairing left is estimated and undone
  (core.residual_lag): 4 ms at 1 rad/s are mm that no map averages out (paper5 trig,
  encoders +5 deg, 10,000 trajectory samples, +4 ms: 3.55 -> 0.8 mm).  One learning
  chain's Kalman filter estimates it beside its weights instead (core.lag_bias): from the
  residuals' level a lag shows only once the deformation is learned, while the filter
  learns the lagged pairs (ur5 trig, tool +0.1 m, n2_only, +4 ms: 2.02 -> 0.109 mm, 0 ms
  0.084).
* Calm replay: a replayed step fits its sample's noise at Algorithm 3's rate, so a
  trusted model random-walked between refits; its rate falls with the trust in the
  anchor, from 1 right after a shift to `trusted_replay_rate` (paper5 trig, intact, 0 ms:
  0.06 mm after a refit, 0.3 mm 50 samples later at rate 1, 0.06-0.08 at 0.1).
* An update that would make any weight non-finite is refused and the model kept.
  Refusals are counted in `counters` (`updates_refused` and one key per reason), which
  also carry the residual lag in use (`residual_lag_ms`).
"""

from collections import deque
import copy
from dataclasses import dataclass
from statistics import median
from typing import Callable, Dict, Generator, List, Optional, Sequence, Tuple

import numpy as np
from scipy.linalg import block_diag

from .background_refit import ProcessRefit, RefitJob, SlicedRefit
from .decomposition import compose, Decomposition
from .deformation_layer import Bake, DeformationLayer, gauge_configurations
from .joint_refit import advance, gauss_newton_steps, refit_chains_steps, run_steps
from .lag_bias import LagBias
from .layer_refit import layer_refit_steps, LayerNormals, pose_velocities, VELOCITY_STEP
from .learner import flatten_poses
from .moving_noise import MovingNoise
from .replay import ReplayMemory
from .residual_lag import ResidualLag, Stamped
from .se3 import invert
from .training import chain_targets, default_rates, learning_chains

__all__ = ['curvature_pull', 'OnlineLearner', 'pose_noise', 'REFITS', 'revolute_span']

# Where the concurrent refits run: in place (deterministic, holds the caller ~100 ms for
# paper5 PSOM), a slice of a few ms per learned sample on a copy (deterministic too), or
# whole in a low-priority worker process (core.background_refit).
REFITS = {'in_place': None, 'sliced': SlicedRefit, 'process': ProcessRefit}

# Above this many weights per chain the O(p^2) Kalman step is too slow for a 1 kHz stream
# (the single 5^5 PSOM has 3125): such a chain learns by replayed Algorithm 3 instead.
_KALMAN_MAX = 1000
# The moving-sample noise term is at most this many times noise_std^2.
_STEP_NOISE_MAX = 100.0
# Residual norms kept for the outlier test, and how many are needed before it is applied.
_RESIDUAL_WINDOW = 512
_RESIDUAL_MIN = 16
# A run of suspicious samples whose first rose above the sample before it by more than this
# many times the model's pose step between them (and by more than half its residual) is a
# change of the robot, not a region the model has not learned yet: along a trajectory a
# model's error changes about as fast as the poses do (OnlineLearner._screen).  By more
# than this many times the tracker's step, the model held, a change of the pairing
# (OnlineLearner._teleported).
_JUMP_FACTOR = 4.0
# Above this many weights in all learning chains a joint Gauss-Newton refit (a solve
# over all of them) is too slow for a live stream: alternating least squares instead.
_GAUSS_NEWTON_MAX = 2400
# Samples over which the running level of the sample weights is averaged.
_WEIGHT_WINDOW = 500
# The model before a shift is restored when its median residual over the second half of
# the probation is at most this many times its median before the shift: the stream agrees
# with it again.  A real deformation keeps it off by the deformation (the shift's samples
# were above outlier_factor times that median).  Comparing with the adapted model instead
# cannot tell: after a run of wrong pairs, the adapted PSOM fits the trajectory's next
# samples as well as the old model while it is off by metres elsewhere.
_REVERT_FACTOR = 2.0

# In concurrent learning a fresh model's deformation layer is trusted to noise_std / this
# (OnlineLearner._trust_fresh_layer).
_LAYER_TRUST = 10.0

# A trusted layer is opened when the median normalised innovation e^T S^-1 e of its last
# 2 x shift_run samples is above this: the mean of the 12 pose numbers' squared errors in
# units of the noise the filter assumes, which residuals consistent with it stay under.
_DRIFT_NIS = 12.0
# The last samples of concurrent learning with the layer, which it is refitted to
# (OnlineLearner._refit_layer): (q, T, weight, the joints' rate, zero without one).
_LAYER_WINDOW = 2000
# A refit's step of the layer by more than this many prior std in any number (1 m, 1 rad at
# prior_std 0.1) is no deformation but a window the layer cannot explain, and is not taken
# (a burst of a stray source's joints in it: weights 3 -> 2e4 in one step, then inf).
_LAYER_STEP_MAX = 10.0
# After a shift, every this many learned samples the adapted model and the one before the
# shift are compared on the samples since (OnlineLearner._check_harm), once the memory of
# them holds _HARM_CELLS cells; at most _HARM_SAMPLES of them.
_HARM_EVERY = 100
_HARM_CELLS = 32
_HARM_SAMPLES = 256
# What a shift replaces besides the weights, kept for the probation and restored with them.
_SHIFT_STATE = ('covariance', 'layer_covariance', '_residuals', 'replay_memory', '_trust',
                '_anchor', '_since_anchor', '_since_shift', '_since_refit', '_weight_level',
                '_weights_open_in', '_weights_learn', '_layer_fresh', '_drift',
                '_layer_level', '_refit_lag', '_layer_window')


@dataclass
class _LayerRefit:
    """The opened layer's refit in flight: its steps, and what it refits."""

    steps: Generator[None, None, LayerNormals]
    chains: List[int]
    index: np.ndarray
    with_lag: bool
    samples: int
    generation: int


def curvature_pull(chain, ridge: np.ndarray, smoothness: float) -> Optional[np.ndarray]:
    """
    Return a chain's curvature pull (p, p) for the refits beside its `ridge` (p,), or None.

    A chain with a local basis (PSOM: `roughness`) is pulled by its curvature, scaled to
    `smoothness` times the ridge's trace, so that a correction learned where the arm went
    is carried smoothly to where it has not been.  None for a chain without `roughness`
    (trig: its global features carry a correction everywhere), for one linear along every
    joint (a PSOM of 2 nodes per joint: nothing to smooth) and for smoothness 0.
    """
    if not smoothness or not hasattr(chain, 'roughness'):
        return None
    R = chain.roughness()
    trace = float(np.trace(R))
    if not trace > 0.0:
        return None
    return (smoothness * float(np.sum(ridge)) / trace) * R


def revolute_span(chain, variances: np.ndarray) -> Optional[np.ndarray]:
    """
    Return the covariance (p, p) of a PSOM chain's weights for a revolute chain's corrections.

    The chain's PSOM.revolute_span, Phi Phi^T, scaled to the mean of `variances` (the plain
    prior per weight) at a node; None where the PSOM has none.  a ~ N(0, I) in the raw
    (1, cos, sin) features leaves every phase of a joint's (cos, sin) pair equally likely,
    as a link's offset is.  (The trig learner's features, orthonormal on each joint's
    range, would make a narrow range's curvature as likely as its mean: the spread falls;
    paper8 PSOM, tool, n2_only, revolute_prior 10: 12.1 mm against 4.2.)  Prismatic joints
    are not of this form: the plain prior still learns them, only without the spread.
    Spreading what a trajectory taught where the nodes cannot hold a revolute joint made
    the model worse (ur5, joints over 2 pi, 5 nodes: 0.12 of the amplitude off; tool,
    n2_only, 10,000 trajectory samples, revolute_prior 100: 848 mm against 588 without).
    """
    span = chain.revolute_span()
    if span is None:
        return None
    return span * (float(np.mean(variances)) / float(np.mean(np.diag(span))))


def pose_noise(position_std: float, orientation_std: float) -> np.ndarray:
    """
    Return the variances (12,) of a flattened pose's numbers relative to a position's.

    A rotation R exp([d]) with d ~ N(0, s^2) per axis moves each entry of R by a sum of two
    of them: variance (2/3) s^2 on average over the nine (each one's depends on R).  A
    tracker's 0.05 deg is 7e-4 there against its 0.2 mm of position noise, 3.5x the std;
    weighted like the positions, the rotation entries' noise set the layer's floor on a
    trajectory (puma560 trig, intact, 10,000 samples: 0.0218 mm, 0.0127 weighted by it).
    """
    variances = np.full(12, 2.0 / 3.0 * (orientation_std / position_std) ** 2)
    variances[3::4] = 1.0
    return variances


class OnlineLearner:
    """
    Stateful online learning of a Decomposition from a stream of (q, pose) samples.

    Options: `prior_std` (prior std of a chain output number after a reset or a shift: m
    or rad), `noise_std` (measurement std: pose noise, stamp and model errors; m on the
    positions), `noise_orientation_std` (the poses' rotation noise per axis, rad, 4.4e-3: 0.25
    deg; the deformation layer weights the rotation entries by it), `memory`
    (samples averaged in steady state), `outlier_factor`, `outlier_floor`
    (residual norm of the 12 pose numbers below which nothing is refused), `shift_run`
    (suspicious samples in a row that make a persistent shift), `gauge` (fix C in
    concurrent mode), `replay` (memory samples learned per concurrent sample),
    `replay_bins` (memory cells per joint), `replay_age` (samples a memory entry lives),
    `stamp_periods` (the largest timing error, in sample periods, that moving samples are
    weighted for: core.moving_noise estimates it up to this),
    `refit_every` (concurrent samples between joint refits over the memory, and between
    refits of an opened deformation layer over its last samples, 0: none),
    `refit_ridge` (pull of a refit towards the anchor, in units of E|h|^2),
    `refit_samples` (memory samples a refit uses at most: bounds its cost),
    `refit_smoothness` (weight of a PSOM chain's curvature in the refits' pull, relative
    to its ridge: the correction a trajectory teaches is carried smoothly into the regions
    it has not visited, 0: none), `curved_ridge_power` (such a chain's ridge on its
    weights scales with the trust to this power, 1: as a trig chain's),
    `shift_ridge` (factor on refit_ridge right after a persistent shift, doubled at every
    move of the anchor until back to 1: a pull of 0.01 E|h|^2 then), `probation`
    (samples after a shift over which the model before it may be restored, 0: never),
    `refits` (where the concurrent refits run, `REFITS`: in_place; sliced, a slice per
    learned sample, or process, their corrections applied when done,
    core.background_refit: for a live stream), `lag_window` (samples over which the
    residual lag of samples with a velocity or a stamp is estimated, 0: none,
    core.residual_lag), `max_lag` (s, the largest lag believed),
    `trusted_replay_rate` (factor on the replayed steps' rate once the anchor is fully
    trusted; 1 right after a shift, geometric in the trust in between), `lag_bias`
    (one learning chain's Kalman filter estimates the lag beside its weights,
    core.lag_bias, instead of from the residuals' level; needs lag_window) and
    `revolute_prior` (weight of a revolute chain's corrections in a PSOM chain's Kalman
    prior, relative to its plain prior, 0: none; revolute_span) and `deformation_layer`
    (the rigid transforms at the learning chains' ends and their joints' offsets are
    learned first, the weights only after a shift those leave unexplained,
    core.deformation_layer; off: the weights alone, as in the paper).
    """

    def __init__(self, decomp: Decomposition, prior_std: float = 0.1,
                 noise_std: float = 1e-3, noise_orientation_std: float = 4.4e-3,
                 memory: float = 2000.0,
                 outlier_factor: float = 8.0, outlier_floor: float = 0.02,
                 shift_run: int = 5, gauge: bool = True, replay: int = 3,
                 replay_bins: int = 12, replay_age: int = 6000, stamp_periods: float = 1.0,
                 refit_every: int = 50, refit_ridge: float = 64.0, refit_samples: int = 500,
                 shift_ridge: float = 0.01 / 64.0, probation: int = 400,
                 refits: str = 'in_place', refit_smoothness: float = 20.0,
                 curved_ridge_power: float = 4.0 / 3.0, lag_window: float = 500.0,
                 max_lag: float = 0.05, trusted_replay_rate: float = 0.1,
                 lag_bias: bool = True, revolute_prior: float = 1.0,
                 deformation_layer: bool = True):
        for name, value in (('prior_std', prior_std), ('noise_std', noise_std),
                            ('noise_orientation_std', noise_orientation_std),
                            ('memory', memory)):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a finite number > 0, got {value}')
        if not (np.isfinite(outlier_factor) and outlier_factor > 1.0):
            raise ValueError(f'outlier_factor must be > 1, got {outlier_factor}')
        if not (np.isfinite(outlier_floor) and outlier_floor >= 0.0):
            raise ValueError(f'outlier_floor must be >= 0, got {outlier_floor}')
        if int(shift_run) < 1:
            raise ValueError(f'shift_run must be >= 1, got {shift_run}')
        self.prior_std = float(prior_std)
        self.noise_std = float(noise_std)
        self.memory = float(memory)
        self.noise_orientation_std = float(noise_orientation_std)
        self._pose_noise = pose_noise(self.noise_std, self.noise_orientation_std)
        # Random-walk relaxation per sample: a steady Kalman filter then averages about
        # `memory` samples along a direction excited by every sample.
        self.relaxation = (self.noise_std / (self.prior_std * self.memory)) ** 2
        self.outlier_factor = float(outlier_factor)
        self.outlier_floor = float(outlier_floor)
        self.shift_run = int(shift_run)
        self.gauge = bool(gauge)
        if int(replay) < 0:
            raise ValueError(f'replay must be >= 0, got {replay}')
        self.replay = int(replay)
        if not (np.isfinite(stamp_periods) and stamp_periods >= 0.0):
            raise ValueError(f'stamp_periods must be >= 0, got {stamp_periods}')
        self.stamp_periods = float(stamp_periods)
        self.moving_noise = MovingNoise(self.stamp_periods ** 2, memory)
        self._replay_settings = (int(replay_bins), int(replay_age))
        if int(refit_every) < 0:
            raise ValueError(f'refit_every must be >= 0, got {refit_every}')
        if not (np.isfinite(refit_ridge) and refit_ridge > 0.0):
            raise ValueError(f'refit_ridge must be a finite number > 0, got {refit_ridge}')
        self.refit_every = int(refit_every)
        self.refit_ridge = float(refit_ridge)
        if not (np.isfinite(refit_smoothness) and refit_smoothness >= 0.0):
            raise ValueError(f'refit_smoothness must be a finite number >= 0, got '
                             f'{refit_smoothness}')
        self.refit_smoothness = float(refit_smoothness)
        if not (np.isfinite(revolute_prior) and revolute_prior >= 0.0):
            raise ValueError(f'revolute_prior must be a finite number >= 0, got '
                             f'{revolute_prior}')
        self.revolute_prior = float(revolute_prior)
        self.deformation_layer = bool(deformation_layer)
        if not (np.isfinite(curved_ridge_power) and curved_ridge_power >= 1.0):
            raise ValueError(f'curved_ridge_power must be a finite number >= 1, got '
                             f'{curved_ridge_power}')
        self.curved_ridge_power = float(curved_ridge_power)
        if int(refit_samples) < 1:
            raise ValueError(f'refit_samples must be >= 1, got {refit_samples}')
        self.refit_samples = int(refit_samples)
        self._anchor_every = max(1, int(replay_age) // 2)
        if not (np.isfinite(shift_ridge) and shift_ridge > 0.0):
            raise ValueError(f'shift_ridge must be a finite number > 0, got {shift_ridge}')
        self.shift_ridge = float(shift_ridge)
        if not (np.isfinite(trusted_replay_rate) and 0.0 < trusted_replay_rate <= 1.0):
            raise ValueError(f'trusted_replay_rate must be in (0, 1], got {trusted_replay_rate}')
        self.trusted_replay_rate = float(trusted_replay_rate)
        if int(probation) < 0:
            raise ValueError(f'probation must be >= 0, got {probation}')
        self.probation = int(probation)
        if refits not in REFITS:
            raise ValueError(f'refits must be one of {", ".join(REFITS)}, got {refits!r}')
        self._deferred = REFITS[refits]() if REFITS[refits] else None
        if not (np.isfinite(lag_window) and lag_window >= 0.0):
            raise ValueError(f'lag_window must be a finite number >= 0, got {lag_window}')
        self.lag = (ResidualLag(lag_window, max_lag, tolerance=self.noise_std) if lag_window
                    else None)
        self._max_lag = float(max_lag)
        self.lag_bias = LagBias(max_lag, lag_window, max_lag) if lag_window and lag_bias else None
        # Bumped by every reset and shift: a deferred refit of an older model is dropped.
        self._generation = 0
        self.counters: Dict[str, float] = {}
        self.reset(decomp)

    def reset(self, decomp: Optional[Decomposition] = None) -> None:
        """Start afresh (after an offline phase or a model load): prior covariance, no history."""
        if decomp is not None:
            for chain in decomp.chains:
                if not hasattr(chain, 'basis'):
                    raise ValueError(f'the {chain.kind} learner has no linear basis; online '
                                     f'learning needs psom or trig')
            self.decomp = decomp
        # The prior P0 = prior_std^2 / E|h|^2 I per chain, E over its training inputs, so
        # prior_std is the prior std of a chain output whatever the basis scale (PSOM
        # |h| <= 1, trig |phi|^2 ~ 3^k).
        prior = []
        for chain in self.decomp.chains:
            H = chain.design(chain.training_inputs())
            scale = float(np.mean(np.sum(H ** 2, axis=1)))
            prior.append(np.full(len(H[0]), self.prior_std ** 2 / scale))
        self._prior = np.concatenate(prior)
        # The refits' curvature pull per unit of trust, per chain (None: ridge alone).
        self._curvature = [curvature_pull(c, self.prior_std ** 2 / p, self.refit_smoothness)
                           for c, p in zip(self.decomp.chains, prior)]
        bounds = np.cumsum([0] + [len(p) for p in prior])
        self._blocks = [slice(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]
        self._full_priors = self._revolute_priors(prior)
        self.layer = (DeformationLayer(self.decomp, self.prior_std, self._max_lag)
                      if self.deformation_layer else None)
        self.layer_lag = 0.0              # s: the samples' lag as the layer estimates it
        # Trusted like the weights; a shift opens it.
        self.layer_covariance = (np.diag(self.layer.prior) * (self.noise_std / self.prior_std)
                                 ** 2 if self.layer else None)
        # Until a shift or the first concurrent sample (_trust_fresh_layer).
        self._layer_fresh = self.layer is not None
        self._layer_chains: Optional[List[int]] = None     # learned with at the last sample
        # Per learning chains and lag, the layer's directions that change the model and their
        # projector (_free_directions).
        self._free: Dict[tuple, Tuple[np.ndarray, np.ndarray]] = {}
        # The squared residual level the layer was last opened to, while concurrent learning
        # refits it to the window of its last samples (None: trusted, or converged).
        self._layer_level: Optional[float] = None
        self._refit_lag = False           # whether the refits estimate the lag too
        self._layer_window: deque = deque(maxlen=_LAYER_WINDOW)
        # The layer's refit in flight (sliced), and the layer's steps taken since it began.
        self._layer_refit: Optional[_LayerRefit] = None
        self._layer_since: Optional[np.ndarray] = None
        # The layer's normalised innovations and squared residuals while concurrent
        # learning trusts it (None: not watched).
        self._drift: Optional[deque] = None
        # Learned samples after a shift until the weights are opened too, unless the layer
        # has explained it by then (None: nothing pending).
        self._weights_open_in: Optional[int] = None
        # With the layer, one learning chain's weights learn only once a shift opened them.
        self._weights_learn = self.layer is None
        self._layered = False             # whether the last sample was learned with it
        self._shift_limit = self.outlier_floor
        # A fresh model is trusted to noise_std (its offline fit); a persistent shift (also
        # one present from the first sample) sets P to the prior for fast adaptation.
        self.covariance = self._prior_matrix() * (self.noise_std / self.prior_std) ** 2
        self._residuals = deque(maxlen=_RESIDUAL_WINDOW)
        self._suspicious = 0
        self._jumped = False                # whether the suspicious run began with a jump
        # Samples since the last persistent shift: a fresh model may shift at once.
        self._since_shift = self._anchor_every
        self._fresh = True
        self._last = None
        self._last_residual: Optional[float] = None      # the screened one, with _last
        # The joints and the pose numbers of the sample _last is of.
        self._last_pair: Optional[tuple] = None
        self._last_stamp: Optional[float] = None     # s, of the last moving sample
        self.moving_noise.reset()
        if self.lag is not None:
            self.lag.reset()
        if self.lag_bias is not None:
            self.lag_bias.reset()
        # The chain whose Kalman filter last estimated the lag beside its weights.
        self._biased_chain: Optional[int] = None
        self._constants: Dict[int, np.ndarray] = {}
        self._since_refit = 0
        self._generation += 1
        # The concurrent refits' anchor: the model (in the fixed gauge) when the memory
        # began, taken at the first concurrent sample after a reset or a shift.
        self._anchor: Optional[List[np.ndarray]] = None
        self._since_anchor = 0
        # Trust in the anchor, a factor on refit_ridge: 1 for a fresh model, shift_ridge
        # right after a persistent shift, doubled every time the anchor moves on.
        self._trust = 1.0
        # Running level of the sample weights: replayed steps are weighted relative to it,
        # so that weighting changes the samples' shares, not Algorithm 3's rates.
        self._weight_level: Optional[float] = None
        self.replay_memory = self._new_memory()
        # After a shift: the state before it, and its model's residuals since.
        self._before_shift: Optional[dict] = None
        self._probation_residuals: List[float] = []
        # After a shift, the state before it again, which the adaptation must beat on the
        # samples since (their memory), beyond the probation (_check_harm).
        self._reference: Optional[dict] = None
        self._harm_memory = self._new_memory()
        # The learning chains whose adaptation was reverted, held until a shift or a switch
        # of mode (None: learning).
        self._held: Optional[List[int]] = None
        self.counters = {'updates': 0, 'updates_refused': 0, 'refused_outlier': 0,
                         'refused_non_finite': 0, 'shifts': 0, 'shifts_reverted': 0,
                         'new_regions': 0, 'refits': 0, 'refits_skipped': 0,
                         'held_for_lag': 0, 'residual_lag_ms': 0.0, 'unexplained_shifts': 0,
                         'drifts': 0, 'layer_refits': 0, 'layer_steps_refused': 0,
                         'adaptations_reverted': 0, 'held_unlearnable': 0,
                         'learning_held': 0.0}

    def _revolute_priors(self, prior: List[np.ndarray]) -> Dict[int, np.ndarray]:
        """
        Return the chains' P0 blocks that are not diagonal, given their variances `prior`.

        A PSOM chain small enough for a Kalman step also gets `revolute_prior` times the
        covariance of the corrections a revolute chain can make (revolute_span), so that a
        correction learned along a trajectory reaches the regions it has not visited.  The
        other chains' P0 is their variances alone, kept as such (a 5^5 PSOM's full block
        would be 78 MB more).
        """
        full = {}
        for j, (chain, variances) in enumerate(zip(self.decomp.chains, prior)):
            span = (revolute_span(chain, variances) if self.revolute_prior
                    and chain.kind == 'psom' and len(variances) <= _KALMAN_MAX else None)
            if span is not None:
                full[j] = np.diag(variances) + self.revolute_prior * span
        return full

    def prior_covariance(self, j: int) -> np.ndarray:
        """Return chain j's prior covariance P0 (p, p), the one after a shift (a copy)."""
        if j in self._full_priors:
            return self._full_priors[j].copy()
        return np.diag(self._prior[self._blocks[j]])

    def _prior_matrix(self) -> np.ndarray:
        """Return P0 of all the weights: the chains' blocks on the diagonal."""
        return block_diag(*(self.prior_covariance(j) for j in range(len(self._blocks))))

    def _new_memory(self) -> ReplayMemory:
        return ReplayMemory(self.decomp.lower, self.decomp.upper, *self._replay_settings)

    def _weights(self, j: int) -> np.ndarray:
        return self.decomp.chains[j].weights.reshape(-1, 12)

    def _set_weights(self, j: int, weights: np.ndarray) -> None:
        chain = self.decomp.chains[j]
        chain.weights = weights.reshape(chain.weights.shape)

    def _refuse(self, reason: str) -> bool:
        self.counters['updates_refused'] += 1
        self.counters[reason] += 1
        return False

    def _screen(self, residual: float, layered: bool, several: bool,
                jump: Callable[[], bool]) -> bool:
        """
        Return True when the sample may be learned; resets P on a persistent shift.

        `layered`: the sample is learned with the deformation layer, which a shift opens
        first (the weights only when it does not explain the shift); `several`: not by one
        chain's Kalman step (concurrent learning); `jump()`: whether the residual rose at once
        since the last sample (`_JUMP_FACTOR`), asked of a suspicious run's first sample.

        For `_anchor_every` samples after a shift, a run of suspicious samples is not a new
        shift but adaptation still to do: on a trajectory the arm keeps entering regions
        it has not visited since the shift, where the model is still the old one and every
        residual is large, and treating each as a shift cleared the memory of the regions
        already adapted (paper5 PSOM, encoders +5 deg: 13 shifts in 10,000 samples).  Such
        a run is learned from its `shift_run`-th sample on, as long as it lasts.  Unless it
        began with a `jump`: entering a region the error grows with the motion, while a
        new deformation raises it at once, and learned as a region, with the samples of
        the deformation before still in the memory and the layer's window, it went to
        metres (the demo: the tool off and the encoders +10 deg 2,500 samples after the
        tool went on, concurrent).  So does a stray joint_states source's burst, its
        joints teleported while the tracker went on: learned as a region, 180 mm instead
        of 0.2 (paper5 PSOM, concurrent, 1,500 samples after the tool); as a shift, its
        probation undoes it.
        """
        self._since_shift += 1
        # No recent distribution yet: right after a reset only the floor can tell a
        # deformation from the model's own error; right after a shift, learn.
        limit = self._outlier_limit(self.outlier_floor if self._fresh else np.inf)
        if residual <= limit:
            self._suspicious = 0
        else:
            if not self._suspicious:
                self._jumped = jump()
            self._suspicious += 1
            if self._suspicious < self.shift_run:
                return False
            if self._since_shift >= self._anchor_every or self._jumped:
                self._shift(layered, several)
            elif self._suspicious == self.shift_run:
                self.counters['new_regions'] += 1
                if layered and several:
                    # The layer fitted the regions seen since the shift and is too sure of
                    # them (as after a switch of mode: _learn_layered).
                    self._open_layer(residual ** 2)
        self._fresh = False
        self._residuals.append(residual)
        return True

    def _teleported(self, residual: float, measured: np.ndarray,
                    before: Optional[tuple]) -> bool:
        """
        Return whether the joints moved at once further than the tracker saw them move.

        `residual` is the sample's, `measured` its pose numbers, `before` the sample
        before it (q, pose numbers; None: none).  Under the model as it is now, the
        residual rose since the sample before by most of itself and by more than the
        tracker's step between the two can make: the pairing changed (a stray joint_states
        source's joints), not the robot.  The sample before is predicted again, by the
        model as it is now: a learning step or a refit between the two changes the
        residual too (ur5 PSOM, tool: with the residual kept from the sample before, a
        refit's correction 10x the tracker's step made a shift, worst 219 -> 455 mm).
        That costs an evaluation of the chains, so only a suspicious run's first sample
        asks.
        """
        if before is None:
            return False
        q, pose = before
        rise = residual - float(np.linalg.norm(pose - flatten_poses(self.decomp.predict(q))[0]))
        return rise > max(_JUMP_FACTOR * float(np.linalg.norm(measured - pose)), residual / 2.0)

    def _outlier_limit(self, default: float) -> float:
        """Return the residual above which a sample is suspicious; `default` without history."""
        if len(self._residuals) < _RESIDUAL_MIN:
            return default
        return max(self.outlier_floor, self.outlier_factor * median(self._residuals))

    def _shift(self, layered: bool, several: bool) -> None:
        """Start over after a persistent shift: the history no longer describes the robot."""
        self.counters['shifts'] += 1
        # A shift within a probation keeps the model before the first on it: the end of a
        # burst of wrong pairs is a shift too, and the model before the burst is the one the
        # stream agrees with again.
        if self._before_shift is None:
            self._reference = self._state()
            self._harm_memory = self._new_memory()
            if self.probation and len(self._residuals) >= _RESIDUAL_MIN:
                self._before_shift = self._reference
                self._probation_residuals = []
        self._held = None
        self.counters['learning_held'] = 0.0
        self._since_shift = 0
        self._generation += 1
        self._suspicious = 0
        # The pre-shift model is a poor anchor: concurrent refits pull weakly towards it,
        # and the trust grows again as the adapted model becomes the anchor.  So also after
        # a shift the layer takes: concurrent steps after it (a switch of mode) would
        # otherwise hold on to what the layer fitted near where the arm was.
        self._trust = self.shift_ridge
        self._anchor = None
        # What the residuals were before: the layer has explained the shift when they are
        # back under the outlier limit they set.
        self._shift_limit = self._outlier_limit(self.outlier_floor)
        self._residuals = deque(maxlen=_RESIDUAL_WINDOW)
        self.replay_memory = self._new_memory()
        self._layer_window = deque(maxlen=_LAYER_WINDOW)
        if not layered:
            self._open_weights()
        else:
            self._open_layer()
            self._layer_fresh = False
            self._drift = None
            # In concurrent learning the layer's first refit comes first: the Kalman steps
            # alone, linearised far from the solution, may not have explained the shift
            # within 2 x shift_run samples (paper8 trig, encoders +5 deg, i.i.d.: the
            # weights opened, 0.41 mm after 10,000 samples instead of 0.0089).
            self._weights_open_in = 2 * self.shift_run + (self.refit_every if several else 0)
            self._weights_learn = False

    def _open_weights(self) -> None:
        """Let the weights adapt at full speed (P0 for a Kalman chain), after a shift."""
        self._weights_open_in = None
        self._weights_learn = True
        self.covariance = self._prior_matrix()

    def _check_explained(self) -> None:
        """Open the weights when the layer has not explained a shift within its samples."""
        if self._weights_open_in is None:
            return
        self._weights_open_in -= 1
        if self._weights_open_in > 0:
            return
        if median(list(self._residuals)[-self.shift_run:]) > self._shift_limit:
            self.counters['unexplained_shifts'] += 1
            self._open_weights()
        self._weights_open_in = None

    def _state(self) -> dict:
        """Return what a shift replaces: the model and the history it was learned with."""
        state = {name: getattr(self, name) for name in _SHIFT_STATE}
        if self._anchor is not None:
            state['_anchor'] = list(self._anchor)     # the gauge fix replaces its items
        state['weights'] = [c.weights.copy() for c in self.decomp.chains]
        return state

    def _put_weights(self, weights: List[np.ndarray]) -> List[np.ndarray]:
        """Give every chain its weights from `weights`; return the ones they had."""
        had = [c.weights for c in self.decomp.chains]
        for chain, w in zip(self.decomp.chains, weights):
            chain.weights = w
        return had

    def _poses_of(self, weights: List[np.ndarray], q: np.ndarray) -> np.ndarray:
        """Return the poses (M, 4, 4) at q (M, n) of the model with `weights` (a _state's)."""
        current = self._put_weights(weights)
        try:
            return compose(self.decomp.chain_outputs(q))
        finally:
            self._put_weights(current)

    def _on_probation(self, q: np.ndarray, T: np.ndarray) -> bool:
        """Score the model before the shift at a sample; True when it is restored."""
        state = self._before_shift
        before = self._poses_of(state['weights'], q[None])[0]
        self._probation_residuals.append(
            float(np.linalg.norm(flatten_poses(T) - flatten_poses(before))))
        if len(self._probation_residuals) < self.probation:
            return False
        self._before_shift = None
        if (median(self._probation_residuals[self.probation // 2:])
                > _REVERT_FACTOR * median(state['_residuals'])):
            return False
        self._restore(state)
        self._reference = None
        self.counters['shifts_reverted'] += 1
        return True

    def _restore(self, state: dict) -> None:
        """Put back the model of `state` (_state) and the history it was learned with."""
        self._put_weights(state['weights'])
        for name in _SHIFT_STATE:
            setattr(self, name, state[name])
        self._generation += 1            # a deferred refit of the dropped model is void
        self._free = {}
        self._suspicious = 0
        self._last = None
        self._last_residual = None
        self._last_pair = None
        self._last_stamp = None

    def _check_harm(self, chains: List[int]) -> None:
        """
        Revert an adaptation that explains the samples since its shift worse than none did.

        When the learning chains cannot express the deformation (n1_only after a tool: N1
        cannot hold a transform that turns with N2's joints), the layer and the weights fit
        it where the arm is, along each segment, and that fit is wrong elsewhere: ur5 PSOM,
        tool +0.1 m, n1_only, +4 ms, 100 mm before the shift and 507 after the first 100
        samples of a 3,000-sample trajectory (docs/LEARNERS.md, phase 18).  The residuals at
        the samples do not show it, each is predicted by a fit to its neighbours; the
        samples since the shift, one per cell of the joint space (`_harm_memory`), do.
        Where the model before the shift has the smaller median residual over them, it is
        put back and `chains` learn nothing more (`held_unlearnable`) until a shift or a
        switch of mode.
        """
        q, T, _ = self._harm_memory.samples(_HARM_SAMPLES)
        measured = flatten_poses(T)
        adapted = np.linalg.norm(measured - flatten_poses(self.decomp.predict(q)), axis=1)
        before = np.linalg.norm(
            measured - flatten_poses(self._poses_of(self._reference['weights'], q)), axis=1)
        if np.median(adapted) <= np.median(before):
            return
        self._restore(self._reference)
        self._reference = None
        self._before_shift = None
        # The screen's level is the restored model's on this robot: a new deformation is
        # a run above it, and a shift.
        self._residuals = deque(before, maxlen=_RESIDUAL_WINDOW)
        self._since_shift = self._anchor_every
        self._held = list(chains)
        self.counters['adaptations_reverted'] += 1
        self.counters['learning_held'] = 1.0

    def learn(self, q: np.ndarray, T: np.ndarray, mode: str,
              rates: Optional[Sequence[float]] = None,
              outputs: Optional[List[np.ndarray]] = None,
              stamp: Optional[float] = None,
              velocity: Optional[np.ndarray] = None) -> Optional[bool]:
        """
        Learn one sample in `mode`; return True if learned, False if refused (counted).

        `rates` scale each chain's correction (default 1: the Kalman gain shares the error
        between the learning chains by itself); `outputs` may pass the orthonormalised chain
        outputs at q, each (4, 4), computed with the current model.  `velocity` (rad/s,
        the joints' at q) or else `stamp` (s, the pose's time) let the learner estimate and
        undo a residual lag of the joint states behind the poses (core.residual_lag); with
        a stamp alone the sample is held until the next stamped one, its neighbour in
        time, and the one held before is learned instead.  With both, the stamp only
        times the sample's motion since the last one (`_learn_moving`).  None: nothing was
        learned or refused (none was held, or it only fed the lag estimate: `held_for_lag`).
        """
        decomp = self.decomp
        q = np.asarray(q, dtype=float)
        T = np.asarray(T, dtype=float)
        if q.shape != (decomp.n_joints,) or T.shape != (4, 4):
            raise ValueError(f'learn needs q ({decomp.n_joints},) and T (4, 4), got '
                             f'{q.shape} and {T.shape}')
        if not learning_chains(mode, decomp.d):
            return False
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(T))):
            return self._refuse('refused_non_finite')
        if velocity is not None and self.lag is not None:
            velocity = np.asarray(velocity, dtype=float)
            if velocity.shape != q.shape:
                raise ValueError(f'learn needs velocity {q.shape}, got {velocity.shape}')
            if not np.all(np.isfinite(velocity)):
                return self._refuse('refused_non_finite')
            q_at_pose = self.lag.at_pose(q, velocity)
            if q_at_pose is not None:
                return self._learn_moving(q_at_pose, T, mode, rates, velocity, stamp)
            stamp = None            # a jump, not a motion: learned as it is, not held
        if outputs is None:
            outputs = [o[0] for o in decomp.chain_outputs(q[None])]
        if stamp is None or self.lag is None:
            return self._learn(q, T, mode, rates, outputs)
        held = self.lag.push(Stamped(q, T, float(stamp), flatten_poses(compose(outputs))),
                             self.residual_lag)
        if held is None:
            return None
        # Nothing else guards these pairs' timing: moving ones wait for the lag estimate.
        return self._learn(held.q, held.sample.T, mode, rates,
                           [o[0] for o in decomp.chain_outputs(held.q[None])],
                           held.pose_velocity, wait_for_lag=True, turn=held.turn,
                           step=held.step, joint_rate=held.rate)

    def _learn_moving(self, q: np.ndarray, T: np.ndarray, mode: str,
                      rates: Optional[Sequence[float]], velocity: np.ndarray,
                      stamp: Optional[float]) -> Optional[bool]:
        """
        Learn at q, the joint state at the pose's time, with the joints' velocity there.

        With the pose's `stamp` the sample is weighed by its own pose velocity over the
        time since the last one: the lag is undone with this velocity, and the step to the
        sample before (the default) is the wrong side's for a negative lag (paper5 trig,
        intact, noise-free, -4 ms: -3.78 ms and 0.018 mm after 2,000 samples).
        """
        # Both configurations in one evaluation of the chains.
        both = self.decomp.chain_outputs(np.stack([q, q - VELOCITY_STEP * velocity]))
        outputs = [o[0] for o in both]
        pose_velocity = pose_velocities([o[:1] for o in both], [o[1:] for o in both])[0]
        period = (None if stamp is None or self._last_stamp is None
                  else float(stamp) - self._last_stamp)
        self._last_stamp = None if stamp is None else float(stamp)
        step = (float(pose_velocity @ pose_velocity) * period ** 2
                if period is not None and period > 0.0 else None)
        return self._learn(q, T, mode, rates, outputs, pose_velocity, step=step,
                           joint_rate=velocity)

    def _learn(self, q: np.ndarray, T: np.ndarray, mode: str,
               rates: Optional[Sequence[float]], outputs: List[np.ndarray],
               pose_velocity: Optional[np.ndarray] = None,
               wait_for_lag: bool = False,
               turn: Optional[np.ndarray] = None,
               step: Optional[float] = None,
               joint_rate: Optional[np.ndarray] = None) -> Optional[bool]:
        """
        Learn a valid sample at q (the joint state at the pose's time, lag undone).

        `outputs` are the chain outputs at q, `pose_velocity` the model's pose velocity
        there when the sample had a neighbour in time (core.residual_lag), `joint_rate` the
        joints' rate it was taken with, `step` the squared pose step to that neighbour
        (default: since the last learned sample).
        With `wait_for_lag` a moving sample only feeds the lag estimate until it is settled
        (a live session's pairs wait for its own time offset estimate instead).
        """
        chains = learning_chains(mode, self.decomp.d)
        # One chain small enough learns by a Kalman step, its lag estimated beside its
        # weights (core.lag_bias) instead of from the residuals' level.
        kalman = len(chains) == 1 and len(self._prior[self._blocks[chains[0]]]) <= _KALMAN_MAX
        biased = kalman and self.lag_bias is not None
        # The layer estimates the lag beside its numbers, as the lag beside a chain's
        # weights does: the residuals' level is not asked.
        layered = self.layer is not None
        beside = biased or layered
        predicted = flatten_poses(compose(outputs))
        # How far the model moved since the last sample: a timing error of tau sample
        # periods makes a pose error of about tau times this step, so a moving sample is a
        # noisier measurement than one taken at rest.  Both poses come from the current
        # model: across a refit the previous prediction is of another model.
        moved = step is not None or self._last is not None
        if step is None:
            step = float(np.sum((predicted - self._last) ** 2)) if moved else 0.0
        measured = flatten_poses(T)
        before, self._last_pair = self._last_pair, (q.copy(), measured)
        self._last = predicted
        error = measured - predicted
        residual = float(np.linalg.norm(error))
        # Screened with the lag estimated beside the model undone: with it in, the arm
        # starting every joint at 1 rad/s after a rest, 4 ms late, was a run of outliers
        # and a shift on a noise-free stream (paper5 trig, tool, n2_only: 0.002 -> 2.3 mm).
        screened = (residual if pose_velocity is None or not beside else
                    float(np.linalg.norm(error - pose_velocity * self._lag_beside(layered))))
        # Most of the residual at once, and more than the motion since the last sample can
        # make: a change of the robot (not a limit fallen under a residual already there).
        last_residual, self._last_residual = self._last_residual, screened
        jump = (last_residual is not None and moved
                and screened - last_residual > max(_JUMP_FACTOR * np.sqrt(step), screened / 2.0))
        if (wait_for_lag and not beside and pose_velocity is not None and not self.lag.settled
                and self.lag.moving(pose_velocity)):
            self._update_lag(error, pose_velocity)
            self.counters['held_for_lag'] += 1
            return None
        if self._before_shift is not None and self._on_probation(q, T):
            return self.learn(q, T, mode, rates)      # with the restored model
        if not self._screen(screened, layered, not kalman,
                            lambda: jump or self._teleported(residual, measured, before)):
            return self._refuse('refused_outlier')
        if self._held is not None:
            if self._held == chains:
                self.counters['held_unlearnable'] += 1
                return None
            # Other learning chains may express what these could not: adapt afresh, the
            # layer opened for them by the shift.
            self._shift(layered, not kalman)
            self._layer_chains = None
        self._check_explained()
        # Not from a shift's probation: its samples carry the deformation not yet learned
        # as much as the lag.
        if pose_velocity is not None and self._before_shift is None and not beside:
            self._update_lag(error, pose_velocity)
        # The concurrent path keeps the largest timing error: its memory keeps the weightier
        # sample of a cell, so with the moving ones weighed alike the poses taken at rest
        # were replaced (paper5 trig, intact, +-4 ms undone: 0.063 / 0.056 -> 0.088 /
        # 0.113 mm with the estimate).
        noise = self._sample_noise(self.moving_noise.slope if kalman else self.stamp_periods ** 2,
                                   step, turn)
        # Once its refits after a shift converged, the layer of concurrent learning weighs
        # its Kalman steps by the measured timing error, as one chain's Kalman step does:
        # with the largest, the rest of a trajectory taught it as much as a tenth of its
        # samples (puma560 trig, encoders +5 deg, 10,000 samples: 0.0181 -> 0.0105 mm).  The
        # refits keep the largest: their lag is held or not yet estimated (paper5 PSOM,
        # same shift, +4 ms: worst 0.217 -> 1.48 mm measured in them).  So does the fresh
        # model's trusted layer: a trajectory's first segments would teach it their noise
        # (ur5 trig, intact: worst 0.0144 -> 0.0204 mm).
        layer_noise = (self._sample_noise(self.moving_noise.slope, step, turn)
                       if layered and not kalman and not self._layer_trusted
                       and self._layer_level is None else noise)
        if moved:
            self.moving_noise.update(step, residual ** 2)
        self._layered = layered
        if layered:
            learned = self._learn_layered(q, T, outputs, mode, kalman, rates, noise,
                                          layer_noise, pose_velocity, joint_rate, biased)
        elif kalman:
            learned = self._kalman(q, T, outputs, chains[0], 1.0 if rates is None
                                   else rates[chains[0]], noise,
                                   pose_velocity if biased else None)
        else:
            learned = self._replayed(q, T, mode, rates, self.noise_std ** 2 / noise)
        if not learned:
            return self._refuse('refused_non_finite')
        self.counters['updates'] += 1
        if self._reference is not None:
            self._harm_memory.add(q, T)
            # After the probation, which tells a run of wrong pairs first and keeps learning.
            if (self._before_shift is None and self._since_shift % _HARM_EVERY == 0
                    and len(self._harm_memory) >= _HARM_CELLS):
                self._check_harm(chains)
        return True

    def _sample_noise(self, tau2: float, step: float, turn: Optional[np.ndarray]) -> float:
        """
        Return a sample's noise variance per pose number for a timing error of tau periods.

        `step` is the model's squared pose step over a sample period, `turn` the change of
        the pose velocity across the sample.  Capped at 100x the noise variance: i.i.d.
        samples (a jump per sample) must not weigh less than a fast trajectory sample does.
        """
        spread = tau2 * step / 12.0
        if turn is not None and self.residual_lag:
            # Where the velocity changes, the lag in use moves the pose by up to
            # |turn| lag more than the correction for it says.  In the concurrent path too:
            # at a new target one such sample took the layer from 0.032 to 0.13 mm (ur5
            # trig, encoders +5 deg, +4 ms, sample 2,809).
            spread += float(turn @ turn) * self.residual_lag ** 2 / 12.0
        return self.noise_std ** 2 * (1.0 + min(spread / self.noise_std ** 2, _STEP_NOISE_MAX))

    @property
    def _layer_trusted(self) -> bool:
        """Whether the layer is the fresh model's, trusted (not opened by a shift or drift)."""
        return self._layer_fresh or self._drift is not None

    def _learn_layered(self, q: np.ndarray, T: np.ndarray, outputs: List[np.ndarray],
                       mode: str, kalman: bool, rates: Optional[Sequence[float]], noise: float,
                       layer_noise: float, pose_velocity: Optional[np.ndarray],
                       joint_rate: Optional[np.ndarray], biased: bool) -> bool:
        """
        Learn with the deformation layer, then with the weights while they are open.

        `noise` is the sample's noise variance for the weights, `layer_noise` for the layer.

        One learning chain's weights take a Kalman step (`kalman`), several chains' the
        replayed steps and refits.

        The weights learn only after a shift the layer left unexplained: learning them on
        a trajectory fits its noise into the map (ur5 trig, intact, n2_only, 10,000
        samples: 2e-8 -> 0.041 mm), while the layer alone, after the tool, ends at 0.0045
        mm at 0 ms and 0.0048 mm with the joint states 4 ms late.  Their target is the pose
        the layer's lag puts at the joint state's time, so that the weights' lag
        (core.lag_bias) is what the layer's leaves.
        """
        chains = learning_chains(mode, self.decomp.d)
        if self._layer_fresh and not kalman:
            self._trust_fresh_layer()
        elif self._layer_chains not in (None, chains):
            # Other chains than the layer learned with (a switch of mode): what it fitted
            # with their numbers held is not to be trusted.  paper5, encoders +10 deg, 100
            # n2_only trajectory samples, then 3,900 concurrent: PSOM 14.5 mm held, 3.1
            # opened here and in each new region after the shift, trig 0.034 (the weights
            # alone: 5.1 and 12.1).
            self._open_layer(self._recent_level())
        self._layer_chains = chains
        # The layer takes all of the error; the rates share it out between the chains.
        rate = 1.0 if rates is None else float(sum(rates[j] for j in chains))
        refitting = self._refitting_layer(kalman)
        undo = self._learn_deformation(q, T, outputs, chains, rate, layer_noise, pose_velocity,
                                       not refitting)
        if undo is None:
            return False
        weight = self.noise_std ** 2 / noise
        if not kalman:
            # Copies: the caller's arrays may be reused buffers.
            self._layer_window.append((q.copy(), T.copy(), weight, np.zeros_like(q)
                                       if joint_rate is None else joint_rate.copy()))
            # After this sample's step, as a refit in place: the step of a refit that ends
            # before it would leave the sample's chain outputs, taken before, stale, and
            # the sample's step would take the refit's correction a second time.
            self._advance_layer_refit()
            if refitting and self._since_shift % self.refit_every == 0:
                self._refit_layer(chains)
        if not self._weights_learn:
            return True
        if pose_velocity is not None:
            T = T.copy()
            T[:3] -= (pose_velocity * self.layer_lag).reshape(3, 4)
        if kalman:
            # Chain j's target is made of the other chains' outputs, which the bake left
            # alone.
            learned = self._kalman(q, T, outputs, chains[0], rate, noise,
                                   pose_velocity if biased else None)
        else:
            learned = self._replayed(q, T, mode, rates, weight)
        if not learned:
            undo()
        return learned

    def _learn_deformation(self, q: np.ndarray, T: np.ndarray, outputs: List[np.ndarray],
                           chains: List[int], rate: float, noise: float,
                           pose_velocity: Optional[np.ndarray],
                           estimate_lag: bool) -> Optional[Callable[[], None]]:
        """
        Take the layer's Kalman step (core.deformation_layer); return its undo (None: none).

        `rate` scales the increment, as it does the weights' correction.

        The layer learns first: what a rigid transform or a joint offset explains is learned
        everywhere at once, and the weights learn what is left.  With the sample's pose
        velocity the lag of its joint state is a parameter too (DeformationLayer.lag): its
        pose error v lag, nearly constant along a segment, would otherwise be taken for a
        twist that is wrong everywhere else.  Unless `estimate_lag`, the lag is held.
        """
        index = self.layer.parameters(chains)
        J = self.layer.jacobian(self.decomp, q[None], [o[None] for o in outputs], index)[0]
        error = flatten_poses(T) - flatten_poses(compose(outputs))
        if pose_velocity is not None:
            error = error - pose_velocity * self.layer_lag
        lagged = pose_velocity is not None and estimate_lag
        if lagged:
            index = np.append(index, self.layer.lag)
            J = np.column_stack([J, pose_velocity])
        block = np.ix_(index, index)
        projector = self._free_directions(chains, lagged)[1]
        P = projector @ self.layer_covariance[block] @ projector
        if self._drift is not None:
            self._check_drift(J, error, P, noise)
        PJ = P @ J.T
        gain = np.linalg.solve(J @ PJ + noise * np.diag(self._pose_noise), PJ.T).T
        # A step that overflows is refused below (the finiteness check is the guard).
        with np.errstate(over='ignore', invalid='ignore'):
            dx = rate * (gain @ error)
        P_new = P - gain @ PJ.T
        P_new = (1.0 - self.relaxation) / 2.0 * (P_new + P_new.T)
        P_new[np.diag_indices_from(P_new)] += self.relaxation * self.layer.prior[index]
        P_new = projector @ P_new @ projector
        if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(P_new))):
            return None
        undo = self._layer_undo(chains)
        self.layer_covariance[block] = P_new
        self._step_layer(dx[:-1] if lagged else dx, dx[-1] if lagged else 0.0,
                         index[:-1] if lagged else index, chains)
        if lagged:
            self.counters['residual_lag_ms'] = self.residual_lag * 1e3
        return undo

    def _step_layer(self, dx: np.ndarray, lag: float, index: np.ndarray,
                    chains: List[int]) -> None:
        """Add `lag` to the layer's lag (within max_lag) and bake dx, of `index`, in `chains`."""
        before = self.layer_lag
        self.layer_lag = float(np.clip(self.layer_lag + lag, -self.layer.max_lag,
                                       self.layer.max_lag))
        if self._layer_refit is not None:       # what a refit in flight must not repeat
            self._layer_since[index] += dx
            self._layer_since[self.layer.lag] += self.layer_lag - before
        for bake in self.layer.bakes(dx, index, chains):
            self._bake(bake)

    def _layer_undo(self, chains: List[int]) -> Callable[[], None]:
        """Return what takes back a layer step: its covariance, lag and bakes into `chains`."""
        saved = (self.layer_covariance.copy(), self.layer_lag,
                 [self._weights(j).copy() for j in chains],
                 None if self._anchor is None else list(self._anchor),
                 None if self.lag_bias is None else self.lag_bias.snapshot())

        def undo() -> None:
            self.layer_covariance, self.layer_lag, weights, self._anchor, lag = saved
            for j, W in zip(chains, weights):
                self._set_weights(j, W)
            if lag is not None:
                self.lag_bias.restore(lag)

        return undo

    def _free_directions(self, chains: List[int],
                         lagged: bool) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return a basis of the layer's numbers of `chains` (and the lag) that change the model.

        And its projector.  DeformationLayer.free_directions, at the gauge_configurations
        over the joints' ranges, of the model as it was when the layer was last opened.
        The layer's steps, covariance and refits keep within them.  Found again every 50
        steps (a learned tool may move the last joint's axis in the tool's frame), they
        changed nothing measurable (ur5 PSOM, tool +0.1 m, concurrent, +4 ms, 10,000
        trajectory samples: 0.831 mm both ways).
        """
        key = (tuple(chains), lagged)
        if key not in self._free:
            free = self.layer.free_directions(self.decomp, chains,
                                              gauge_configurations(self.decomp))
            if lagged:
                free = block_diag(free, np.ones((1, 1)))
            self._free[key] = free, free @ free.T
        return self._free[key]

    def _trust_fresh_layer(self) -> None:
        """
        Trust a fresh model's layer to noise_std / _LAYER_TRUST, and watch it for drifts.

        Concurrent learning's layer has every place and every joint (paper5: 23 numbers, 14
        in n2_only), and trusted like the weights it fitted the offline fit's interpolation
        error along a trajectory's first segments (paper5 PSOM, intact, 1,000 samples: 1.37x
        the offline error; 1.15x so).  The lag is a nuisance, not the model's: its full
        prior.
        """
        lag = self.layer.lag
        self.layer_covariance = self.layer_covariance / _LAYER_TRUST ** 2
        self.layer_covariance[lag, lag] = self.layer.prior[lag]
        self._layer_fresh = False
        self._drift = deque(maxlen=2 * self.shift_run)

    def _check_drift(self, J: np.ndarray, error: np.ndarray, P: np.ndarray,
                     noise: float) -> None:
        """
        Open the trusted layer when its residuals are persistently above the noise.

        A deformation under the shift limit (a few mm) is a drift, which the trusted layer
        would learn over thousands of samples.  It is opened to the residuals' level, not
        to the full prior as after a shift: a prior far wider than the deformation lets
        the few segments seen fit the noise into the map (docs/LEARNERS.md, phase 10).
        """
        S = J @ P @ J.T + noise * np.diag(self._pose_noise)
        self._drift.append((float(error @ np.linalg.solve(S, error)), float(error @ error)))
        if (len(self._drift) < self._drift.maxlen
                or median([nis for nis, _ in self._drift]) <= _DRIFT_NIS):
            return
        self._open_layer(median([squared for _, squared in self._drift]))
        self._drift = None
        self.counters['drifts'] += 1

    def _recent_level(self) -> float:
        """Return the median squared residual of the last shift_run learned samples."""
        return median([r * r for r in list(self._residuals)[-self.shift_run:]])

    def _open_layer(self, level: float = np.inf) -> None:
        """
        Open the layer to a deformation of squared residual `level`, the lag to its prior.

        The full prior by default, as after a shift.
        """
        lag = self.layer.lag
        self._layer_level = min(float(level), self.prior_std ** 2)
        self._free = {}         # found again at the model as it is now
        self._refit_lag = False
        self.layer_covariance = (np.diag(self.layer.prior) * self._layer_level
                                 / self.prior_std ** 2)
        self.layer_covariance[lag, lag] = self.layer.prior[lag]

    def _refitting_layer(self, kalman: bool) -> bool:
        """
        Return whether the layer is being refitted (_refit_layer), its lag held meanwhile.

        In concurrent learning (not one chain's Kalman step), from an opening until the
        refits converge.  Meanwhile the Kalman steps hold the lag, and only the refits'
        second stage estimates it: far from the solution it takes up the deformation along
        a segment (ur5 trig, encoders +5 deg, joint states 4 ms late: at the 50 ms limit
        after 50 samples), and a refit that estimates it beside the rest from the first is
        held there by it (5.9 mm after 10,000 samples).  The Kalman steps estimate it again
        once the refits converged.
        """
        return not kalman and bool(self.refit_every) and self._layer_level is not None

    def _refit_layer(self, chains: List[int]) -> None:
        """
        Refit the opened layer's numbers to the last samples: one Gauss-Newton step.

        Each Kalman step of the layer linearises at the model as it was at that sample.
        After a large shift (ur5, encoders +5 deg: 86 mm) the covariance those steps leave
        has shrunk along directions linearised far from the solution, and on a trajectory
        the layer then converges over thousands of samples (ur5 trig, concurrent: 0.77 mm
        after 4,000; one step over the last 2,000 samples from there: 0.026).  A step over
        the window (`_LAYER_WINDOW`) relinearises at the current model; the replay memory's
        one sample per cell is too few on a trajectory (paper5: ~200 after 2,000 samples).
        Its prior is the one the layer was opened to (`_layer_level`), not the covariance
        since; the samples count at their precision, their poses taken back by the lag the
        layer believes now.

        First with the lag held (`_refitting_layer`), until a step is within the noise;
        then with the lag too, until that holds over a full window.  The refits then stop
        and the Kalman steps average the noise over more samples than the window holds
        (refitting on, paper5 trig, encoders +5 deg: 0.060 mm after 4,000 samples instead
        of 0.030).
        """
        index = self.layer.parameters(chains)
        if len(self._layer_window) * 12 < len(index) + 1:
            return
        if self._layer_refit is not None:
            # Due again with one in flight: it ends now, as a joint refit does.
            self._advance_layer_refit(wait=True)
        q, T, weights, joint_rate = (np.array(a) for a in zip(*self._layer_window))
        prior = self.layer.prior[index] * self._layer_level / self.prior_std ** 2
        if self._refit_lag:
            prior = np.append(prior, self.layer.prior[self.layer.lag])
        precision = np.outer(weights, 1.0 / self._pose_noise) / self.noise_std ** 2
        # Sliced like the joint refits: on a copy, so that the Kalman steps meanwhile leave
        # the model it linearises at alone.
        sliced = isinstance(self._deferred, SlicedRefit)
        model = copy.deepcopy(self.decomp) if sliced else self.decomp
        steps = layer_refit_steps(model, self.layer, q, T, precision, joint_rate, index,
                                  self.layer_lag, self._refit_lag, prior)
        self._layer_refit = _LayerRefit(steps, chains, index, self._refit_lag, len(q),
                                        self._generation)
        self._layer_since = np.zeros(len(self.layer.prior))
        if not sliced:
            self._advance_layer_refit(wait=True)

    def _advance_layer_refit(self, wait: bool = False) -> None:
        """Run the layer's refit in flight a slice on (`wait`: to its end); take its step."""
        refit = self._layer_refit
        if refit is None:
            return
        done, normals = advance(refit.steps)
        while wait and not done:
            done, normals = advance(refit.steps)
        if not done:
            return
        self._layer_refit = None
        if (refit.generation != self._generation or refit.chains != self._layer_chains
                or self._layer_level is None):
            return              # the opened layer it refitted is gone (a reset, a shift)
        self._end_layer_refit(refit, normals)

    def _end_layer_refit(self, refit: '_LayerRefit', normals: LayerNormals) -> None:
        """Take a refit's step; close the refits when it is within the noise (with the lag)."""
        index, chains = refit.index, refit.chains
        free = self._free_directions(chains, refit.with_lag)[0]
        dx = normals.step(free)
        limit = _LAYER_STEP_MAX * np.sqrt(self.layer.prior[index])
        if not (np.all(np.isfinite(dx)) and np.all(np.abs(dx[:len(index)]) <= limit)):
            self.counters['layer_steps_refused'] += 1
            return
        # The step goes from the model the refit was summed at: the layer's Kalman steps
        # since (a sliced refit's ~16 samples) are taken back, not added on top of it.
        since = self._layer_since[np.append(index, self.layer.lag) if refit.with_lag else index]
        move = dx - since
        undo = self._layer_undo(chains)
        self._step_layer(move[:len(index)], move[-1] if refit.with_lag else 0.0, index, chains)
        if not all(np.all(np.isfinite(self._weights(j))) for j in chains):
            undo()              # a step that overflows the model is not taken
            return
        if self.lag is not None:        # else no sample has a pose velocity
            self.counters['residual_lag_ms'] = self.residual_lag * 1e3
        # Converged when the step is within the window's noise; then once more with the
        # lag, which the residuals left by the other numbers can now tell.
        if normals.converged(dx):
            if refit.with_lag and refit.samples == _LAYER_WINDOW:
                self._layer_level = None
                # The Kalman steps go on from the refit's posterior, which holds how the
                # lag and the other numbers trade off over the window.
                full = np.append(index, self.layer.lag)
                self.layer_covariance[full, :] = 0.0
                self.layer_covariance[:, full] = 0.0
                self.layer_covariance[np.ix_(full, full)] = normals.covariance(free)
            self._refit_lag = True
        self.counters['layer_refits'] += 1

    def _bake(self, bake: Bake) -> None:
        """Apply a layer increment to its chain's weights, the anchor and the lag's filter."""
        j = bake.chain

        def baked(*weights: np.ndarray) -> List[np.ndarray]:
            # Side by side, the weights and the anchor map in one pass.
            W = self._transformed(j, np.concatenate(weights, axis=1), bake.left, bake.right)
            if bake.offset is not None:
                W = self.decomp.chains[j].shifted_weights(bake.offset, W)
            return np.split(W, len(weights), axis=1)

        if self.lag_bias is not None and self.lag_bias.holds(self._weights(j)):
            self.lag_bias.transform(lambda W: baked(W)[0])
        if self._anchor is None:
            self._set_weights(j, baked(self._weights(j))[0])
        else:
            W, self._anchor[j] = baked(self._weights(j), self._anchor[j])
            self._set_weights(j, W)

    def _update_lag(self, error: np.ndarray, pose_velocity: np.ndarray) -> None:
        self.lag.update(error, pose_velocity)
        self.counters['residual_lag_ms'] = self.residual_lag * 1e3

    @property
    def residual_lag(self) -> Optional[float]:
        """Return the lag (s) of the joint states behind the poses in use, None: not estimated."""
        if self.lag is None:
            return None
        return self.lag.lag + self._lag_beside(self._layered)

    def _lag_beside(self, layered: bool) -> float:
        """
        Return the lag (s) estimated beside the model, which q does not have undone.

        That is the lag beside a chain's weights, in use while they are the ones it set (a
        concurrent step after a switch of mode, or a load, moves them without it), and the
        layer's when the sample is `layered`.
        """
        j = self._biased_chain
        beside = (j is not None and self.lag_bias is not None
                  and self.lag_bias.holds(self._weights(j)))
        return (self.lag_bias.lag if beside else 0.0) + (self.layer_lag if layered else 0.0)

    def retime(self, seconds: float) -> None:
        """Move the residual lag left with the pairing, whose time offset grew by `seconds`."""
        if self.lag is not None:
            self.lag.move(float(seconds))
            if self.lag_bias is not None:
                self.lag_bias.move(float(seconds))
            if self.layer is not None:
                self.layer_lag += float(seconds)
            self.counters['residual_lag_ms'] = self.residual_lag * 1e3

    def _kalman(self, q: np.ndarray, T: np.ndarray, outputs: List[np.ndarray], j: int,
                rate: float, noise: float, pose_velocity: Optional[np.ndarray]) -> bool:
        """
        Kalman step of the one learning chain j: the model is linear in its weights.

        With a lag estimated beside the weights (core.lag_bias), `pose_velocity` is the
        sample's (None: it has no neighbour in time, or no lag is estimated).
        """
        decomp = self.decomp
        target = chain_targets(decomp, q, T, outputs)[j]
        block = self._blocks[j]
        h = decomp.chains[j].basis(q[decomp.slices[j]])
        P = self.covariance[block, block]
        Ph = P @ h
        variance = h @ Ph + noise
        gain = Ph / variance
        if self.lag_bias is None:
            W = self._weights(j)
            W_new = W + np.outer(rate * gain, flatten_poses(target) - h @ W)
        else:
            saved = self.lag_bias.snapshot()
            W = self.lag_bias.weights(self._weights(j))
            velocity = np.zeros(12)
            if pose_velocity is not None:
                # The lag's pose error v lag in chain j's target space (linear in the pose).
                V = np.zeros((4, 4))
                V[:3] = pose_velocity.reshape(3, 4)
                velocity = flatten_poses(chain_targets(decomp, q, V, outputs)[j])
            # A step that overflows is undone below (the finiteness check is the guard).
            with np.errstate(over='ignore', invalid='ignore'):
                W_new = self.lag_bias.step(h, rate * gain, flatten_poses(target) - h @ W,
                                           velocity, variance)
        P_new = P - np.outer(gain, Ph)
        P_new = ((1.0 - self.relaxation) / 2.0) * (P_new + P_new.T)
        if j in self._full_priors:
            P_new += self.relaxation * self._full_priors[j]
        else:
            P_new[np.diag_indices_from(P_new)] += self.relaxation * self._prior[block]
        if not (np.all(np.isfinite(W_new)) and np.all(np.isfinite(P_new))):
            if self.lag_bias is not None:
                self.lag_bias.restore(saved)
            return False
        self._set_weights(j, W_new)
        self.covariance[block, block] = P_new
        if self.lag_bias is not None:
            self._biased_chain = j
            self.counters['residual_lag_ms'] = self.residual_lag * 1e3
        return True

    def _replayed(self, q: np.ndarray, T: np.ndarray, mode: str,
                  rates: Optional[Sequence[float]], weight: float) -> bool:
        """
        Algorithm 3 (normalised LMS, rates 1/d) on replayed samples, and joint refits.

        Several chains learning at once is bilinear: a covariance of one chain, built while
        the others had other values, goes stale and a Kalman step then diverges on
        trajectories.  Algorithm 3 is stable on i.i.d. samples, and the replayed memory
        makes the stream about i.i.d.; each replayed step is scaled by its sample's
        `weight` (precision: a moving sample with a timing error is a noisier measurement)
        relative to the recent weights, never above Algorithm 3's rate.  Every
        `refit_every` samples the learning chains are refitted to the memory (`_refit`).
        """
        decomp = self.decomp
        chains = learning_chains(mode, decomp.d)
        rates = default_rates(mode, decomp.d) if rates is None else rates
        if self._anchor is None:
            if self.gauge:
                self._fix_gauge()
            self._anchor = [self._weights(j).copy() for j in range(decomp.d)]
            self._since_anchor = 0
        self._apply_deferred_refit()
        saved = [self._weights(j).copy() for j in chains]
        if self._weight_level is None:
            self._weight_level = weight
        self._weight_level += (weight - self._weight_level) / _WEIGHT_WINDOW
        # The sample joins the memory and is learned only when drawn, like every cell: a
        # region the arm dwells in gets no more weight than one it passed through.
        self.replay_memory.add(q, T, weight)
        # Calm replay (above): the rate falls from 1 right after a shift to
        # trusted_replay_rate at full trust, geometrically in the trust.
        distrust = (np.log(self._trust) / np.log(self.shift_ridge)
                    if self.shift_ridge < 1.0 else 0.0)
        calm = min(1.0, self.trusted_replay_rate ** (1.0 - distrust))
        # A step that overflows is undone below: the finiteness check is the guard, so the
        # NaN/inf arithmetic after it stays silent.
        with np.errstate(over='ignore', invalid='ignore'):
            for qi, Ti, wi in self.replay_memory.draw(self.replay):
                share = min(1.0, wi / self._weight_level) * calm
                targets = chain_targets(decomp, qi, Ti)
                for j in chains:
                    h = decomp.chains[j].basis(qi[decomp.slices[j]])
                    W = self._weights(j)
                    error = flatten_poses(targets[j]) - h @ W
                    self._set_weights(j, W + np.outer(h * (rates[j] * share / (h @ h)),
                                                      error))
        if not all(np.all(np.isfinite(self._weights(j))) for j in chains):
            for j, W in zip(chains, saved):
                self._set_weights(j, W)
            self.replay_memory.undo_add()
            return False
        self._since_refit += 1
        if self.refit_every and self._since_refit >= self.refit_every:
            self._since_refit = 0
            self._refit(chains)
        if self.gauge:
            self._fix_gauge()
        self._since_anchor += 1
        if self._since_anchor >= self._anchor_every:
            # The memory drops samples older than replay_age: the anchor moves on to the
            # model that holds them before the first sample since the anchor goes.
            self._since_anchor = 0
            self._anchor = [self._weights(j).copy() for j in range(decomp.d)]
            # The new anchor holds the samples since the old one: more trusted (after a
            # shift, full trust returns after log2(1 / shift_ridge) moves).
            self._trust = min(1.0, 2.0 * self._trust)
        return True

    def _refit(self, chains: List[int]) -> None:
        """
        Refit the learning chains to the memory, with a ridge towards the anchor.

        Jointly by Gauss-Newton on the composed pose when the chains are small enough
        (core.joint_refit.gauss_newton_refit: the chains' shared corrections in one step,
        where alternating least squares zig-zags), else by alternating least squares.
        The ridge pulls towards the anchor (the model when the memory began), not the
        current weights: refitting the same memory every few samples then converges to one
        regularised solution instead of creeping towards the memory's plain least squares,
        whose noise the directions the memory barely excites amplify (the do-no-harm case).
        Rows are weighted by the samples' weights relative to their mean, so moving samples
        count less than samples at rest while the ridge keeps its strength.
        """
        q, T, weights = self.replay_memory.samples(self.refit_samples)
        if not len(q):
            return
        if self._deferred is not None:
            if self._deferred.finishes_in_caller:
                # A refit of a full memory can take more slices than refit_every: the one
                # in flight finishes now (its last slice or two) rather than this one
                # being lost.
                self._apply_deferred_refit(wait=True)
            elif self._deferred.busy():     # a worker process's refit still in flight
                self.counters['refits_skipped'] += 1
                return
        ridge = [self._ridge(j) for j in chains]
        anchors = [self._anchor[j].copy() for j in chains]
        rows = weights / np.mean(weights)
        method = (gauss_newton_steps if sum(12 * len(r) for r in ridge) <= _GAUSS_NEWTON_MAX
                  else refit_chains_steps)
        job = RefitJob(method, q, T, tuple(chains), tuple(ridge), tuple(anchors), rows)
        if self._deferred is None:
            run_steps(job.steps(self.decomp, False))
        else:
            self._deferred.submit(self.decomp, job, self._generation)
        self.counters['refits'] += 1

    def _ridge(self, j: int) -> np.ndarray:
        """
        Return chain j's pull towards the anchor: (p,) on its weights, or (p, p).

        refit_ridge * E|h|^2 on every weight (the basis scale differs between PSOM and
        trig), times the trust in the anchor.  A chain pulled by its curvature too has
        its ridge on the weights fall faster with the trust, as trust^curved_ridge_power
        (4/3): right after a shift the old model is a poor guide to the regions a
        trajectory has not reached yet, while a smooth correction is as likely as ever.
        Between them the two carry the correction learned where the arm went smoothly to
        where it has not been (paper5 PSOM, encoders +5 deg, 10,000 trajectory samples:
        7.7 -> 1.2 mm).
        """
        # E|h|^2 per weight: the prior variance per weight is prior_std^2 / E|h|^2.
        ridge = self.prior_std ** 2 / self._prior[self._blocks[j]]
        curvature = self._curvature[j]
        pull = self.refit_ridge * self._trust
        if curvature is None:
            return pull * ridge
        return (np.diag(self._trust ** (self.curved_ridge_power - 1.0) * pull * ridge)
                + pull * curvature)

    def _apply_deferred_refit(self, wait: bool = False) -> None:
        """Run a deferred refit on; add its corrections to the weights as they are now."""
        if self._deferred is None:
            return
        corrections = self._deferred.take(self._generation, wait)
        if corrections is None:
            return
        updated = [(j, self._weights(j) + c.reshape(-1, 12)) for j, c in corrections]
        if all(np.all(np.isfinite(W)) for _, W in updated):
            for j, W in updated:
                self._set_weights(j, W)

    def close(self) -> None:
        """Drop a deferred refit in flight and stop its worker process, if any."""
        if self._deferred is not None:
            self._deferred.close()

    def wait_refit(self) -> None:
        """Finish the refits in flight (the memory's, the layer's) and apply them."""
        self._apply_deferred_refit(wait=True)
        self._advance_layer_refit(wait=True)

    def _fix_gauge(self) -> None:
        """Move C = N_j(reference) of each identity-at-reference chain into its neighbour."""
        decomp = self.decomp
        ref = decomp.reference[None]
        if decomp.variant == 'K':
            # N_{j-1} C C^-1 N_j, last chain first so each fixed chain stays fixed.
            for j in range(decomp.d - 1, 0, -1):
                C = decomp.chain_outputs(ref)[j][0]
                self._transform(j, left=invert(C))
                self._transform(j - 1, right=C)
        else:
            for j in range(decomp.d - 1):
                C = decomp.chain_outputs(ref)[j][0]
                self._transform(j, right=invert(C))
                self._transform(j + 1, left=C)

    def _transform(self, j: int, left: np.ndarray = None, right: np.ndarray = None) -> None:
        """
        Re-express chain j as left @ N_j or N_j @ right (rigid), exactly in its weights.

        The refits' anchor is re-expressed with it: the ridge then measures how far the
        model is from the anchor's kinematics, not how far the gauge has moved (a gauge
        move is flat for the data only to first order, and a ridge across it stalls the
        refits).
        """
        self._set_weights(j, self._transformed(j, self._weights(j), left, right))
        if self._anchor is not None:
            self._anchor[j] = self._transformed(j, self._anchor[j], left, right)

    def _transformed(self, j: int, weights: np.ndarray, left: Optional[np.ndarray],
                     right: Optional[np.ndarray]) -> np.ndarray:
        """
        Return chain j's weights (p, 12 m) for left @ N_j @ right (None: the identity).

        m maps of the chain's basis side by side (the weights and the anchor) map alike.
        """
        W = weights.reshape(len(weights), -1, 3, 4)
        if right is not None:
            W = W @ right
        if left is not None:
            # Row 4 of N_j is (0, 0, 0, 1) = the constant function: its weights u solve
            # basis(q) @ u = 1, so the translation of `left` is added through u.
            W = left[:3, :3] @ W + self._constant(j)[:, None, None, None] * \
                np.concatenate([np.zeros((3, 3)), left[:3, 3:]], axis=1)
        return W.reshape(len(weights), -1)

    def _constant(self, j: int) -> np.ndarray:
        """Return weights u with basis(q) @ u = 1 for every q of chain j (cached)."""
        if j not in self._constants:
            chain = self.decomp.chains[j]
            H = chain.design(chain.training_inputs())
            self._constants[j] = np.linalg.lstsq(H, np.ones(len(H)), rcond=None)[0]
        return self._constants[j]
