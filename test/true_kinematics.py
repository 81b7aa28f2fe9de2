"""Test helper: chain "learners" that return the true subchain kinematics K_j exactly."""

from kdecomp_ros.core.se3 import invert
import numpy as np


class TrueChain:
    """Chain j of the K form: K(ref varied in chain j), left-multiplied by K(ref)^-1 if j > 0."""

    kind = 'true'
    supports_online = False

    def __init__(self, robot, reference, block, first):
        self.robot, self.reference, self.block, self.first = robot, reference, block, first
        self.lower, self.upper = robot.lower[block], robot.upper[block]

    @property
    def n_inputs(self):
        return self.block.stop - self.block.start

    def predict(self, q):
        full = np.tile(self.reference, (len(q), 1))
        full[:, self.block] = q
        T = self.robot.fk(full)
        return T if self.first else invert(self.robot.fk(self.reference))[None] @ T


def true_chains(robot, reference, sizes):
    """Return the exact K1 ... Kd of `robot` for chain lengths `sizes` at `reference`."""
    bounds = np.cumsum([0] + list(sizes))
    return [TrueChain(robot, reference, slice(a, b), i == 0)
            for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))]
