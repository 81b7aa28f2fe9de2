"""
Gaussian Mixture Model / Regression learner of one chain (offline), through `gmr`.

The joint density of (joint values, 12 pose numbers) is modelled by a GMM fitted with EM;
the pose at a query is the GMR conditional mean.  Inputs and outputs are standardised
before fitting so that metres and radians weigh alike.
"""

from typing import Optional, Sequence
import warnings

from gmr import GMM
import numpy as np

from .grid import axis_nodes, grid_points
from .learner import flatten_poses, unflatten_poses

__all__ = ['GMMLearner', 'default_components']

# Derivatives of the GMR mean are taken by central differences with this step (rad).
_FD_STEP = 1e-6


def default_components(n_samples: int) -> int:
    """
    Choose the number of mixture components for n_samples training samples.

    The paper found the best count roughly proportional to the number of samples; on the
    paper8_gmm chains one component per 16 samples was best (`kdecomp reproduce fig10`),
    capped at 128 to bound the EM time.
    """
    return int(np.clip(round(n_samples / 16), 1, 128))


class GMMLearner:
    """GMM/GMR approximation of a chain's kinematic function; offline only."""

    kind = 'gmm'
    supports_online = False

    def __init__(self, lower: Sequence[float], upper: Sequence[float], grid: Sequence[int],
                 spacing: str = 'equidistant', components: Optional[int] = None,
                 seed: int = 0):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.grid = tuple(int(g) for g in grid)
        self.spacing = spacing
        self.components = components
        self.seed = seed
        self.gmm: Optional[GMM] = None
        self.scale_mean = np.zeros(len(self.lower) + 12)
        self.scale_std = np.ones(len(self.lower) + 12)

    @property
    def n_inputs(self) -> int:
        """Return the number of joints of the chain."""
        return len(self.lower)

    def training_inputs(self) -> np.ndarray:
        """Return a PSOM-like grid over the joint ranges, as in the paper's Section V-C."""
        return grid_points(axis_nodes(self.lower, self.upper, self.grid, self.spacing))

    def fit(self, q: np.ndarray, T: np.ndarray) -> None:
        """Fit the mixture by EM (k-means++ start, seeded)."""
        X = np.hstack([np.atleast_2d(q), flatten_poses(np.asarray(T, dtype=float))])
        self.scale_mean = X.mean(axis=0)
        # Constant columns (e.g. a pose entry that never changes) keep unit scale.
        std = X.std(axis=0)
        self.scale_std = np.where(std > 1e-12, std, 1.0)
        k = self.components or default_components(len(X))
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            self.gmm = GMM(n_components=k, random_state=self.seed).from_samples(
                (X - self.scale_mean) / self.scale_std, init_params='kmeans++')

    def predict(self, q: np.ndarray) -> np.ndarray:
        """GMR conditional-mean poses (N, 4, 4)."""
        if self.gmm is None:
            raise RuntimeError('GMM learner used before fit')
        q = np.atleast_2d(np.asarray(q, dtype=float))
        k = self.n_inputs
        z = (q - self.scale_mean[:k]) / self.scale_std[:k]
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            y = self.gmm.predict(np.arange(k), z)
        return unflatten_poses(y * self.scale_std[k:] + self.scale_mean[k:])

    def derivative(self, q: np.ndarray) -> np.ndarray:
        """Central-difference derivatives of the GMR mean, (N, k, 4, 4)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.zeros((len(q), self.n_inputs, 4, 4))
        for j in range(self.n_inputs):
            step = np.zeros(self.n_inputs)
            step[j] = _FD_STEP
            out[:, j] = (self.predict(q + step) - self.predict(q - step)) / (2 * _FD_STEP)
        out[..., 3, 3] = 0.0
        return out

    def learn(self, q: np.ndarray, T: np.ndarray, rate: float) -> None:
        """GMM learning is offline only (the paper uses it for Section V-C)."""
        raise NotImplementedError('the gmm learner has no online updates; use psom or trig')

    def to_arrays(self) -> dict:
        """Mixture parameters and the standardisation."""
        if self.gmm is None:
            raise RuntimeError('GMM learner used before fit')
        return {'grid': np.array(self.grid), 'spacing': np.array(self.spacing),
                'lower': self.lower, 'upper': self.upper, 'seed': np.array(self.seed),
                'priors': self.gmm.priors, 'means': self.gmm.means,
                'covariances': self.gmm.covariances,
                'scale_mean': self.scale_mean, 'scale_std': self.scale_std}

    @classmethod
    def from_arrays(cls, arrays: dict) -> 'GMMLearner':
        """Rebuild from `to_arrays` output; shapes are checked."""
        learner = cls(arrays['lower'], arrays['upper'], [int(g) for g in arrays['grid']],
                      str(arrays['spacing']), seed=int(arrays['seed']))
        priors = np.asarray(arrays['priors'], dtype=float)
        means = np.asarray(arrays['means'], dtype=float)
        cov = np.asarray(arrays['covariances'], dtype=float)
        dim = learner.n_inputs + 12
        k = len(priors)
        if priors.ndim != 1 or means.shape != (k, dim) or cov.shape != (k, dim, dim):
            raise ValueError('GMM arrays have inconsistent shapes')
        learner.components = k
        learner.scale_mean = np.asarray(arrays['scale_mean'], dtype=float).reshape(dim)
        learner.scale_std = np.asarray(arrays['scale_std'], dtype=float).reshape(dim)
        learner.gmm = GMM(n_components=k, priors=priors, means=means, covariances=cov,
                          random_state=learner.seed)
        return learner
