"""
Checks of incoming joint states and poses before anything learns from them (ROS-free).

Every check raises `InvalidMessage` with a short `reason` key (what the nodes count in their
diagnostics, see `Rejections`) and a human-readable `detail` (what they log).  Joint states
are mapped by name, never by position, so a publisher may order its joints as it likes.
Messages are read by field name only (calibration.fields), so live rclpy messages and
messages deserialised from a bag are checked alike.
"""

import math
from typing import Dict, Optional, Sequence

import numpy as np

from ..contract import rejected_key
from ..core.se3 import matrix_of_pose_floats

__all__ = ['InvalidMessage', 'JointMap', 'MAX_POSITION', 'Rejections', 'check_pose',
           'check_range']

# m: a pose further from the base than this is a broken tracker, not a robot; the bound also
# keeps every online update finite.
MAX_POSITION = 1e6


class InvalidMessage(ValueError):
    """A message that must not be used; `reason` is a stable key for counting."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f'{reason}: {detail}')
        self.reason = reason
        self.detail = detail


class JointMap:
    """
    Maps named joint positions onto the node's joint order.

    A driver sends the same names in the same order in every message (at up to 1 kHz), so
    the mapping of the last names seen is kept and reused while they repeat: one list
    comparison instead of the checks and the dictionary per message.
    """

    def __init__(self, names: Sequence[str]):
        self.names = list(names)
        self.index: Dict[str, int] = {n: i for i, n in enumerate(self.names)}
        self._seen: Optional[list] = None         # the names of the last message mapped
        self._take: Optional[np.ndarray] = None   # their positions in the node's order

    def select(self, names: Sequence[str], values: Sequence[float]) -> Optional[np.ndarray]:
        """
        Return the node's joints in its order from (names, values); None when none is named.

        Other joints in the message are ignored: a driver publishes every joint it has
        (gripper fingers, a second arm) in one joint_states.  A message naming some of the
        node's joints but not all is refused (`missing_names`), as is one naming a joint twice
        or whose lengths disagree; only the node's own joints must be finite.
        """
        names = list(names)
        if len(values) != len(names):
            raise InvalidMessage('length_mismatch',
                                 f'{len(names)} names but {len(values)} positions')
        take = self._take_for(names)
        if take is None:
            return None
        q = np.asarray(values, dtype=float)[take]
        if not np.isfinite(q).all():
            raise InvalidMessage('non_finite', f'non-finite joint positions {q.tolist()}')
        return q

    def rows(self, names: Sequence[str], values: np.ndarray) -> np.ndarray:
        """
        As `positions` for many configurations at once: values (N, len(names)) -> (N, n).

        A row with a non-finite joint refuses the whole message (`non_finite`).
        """
        names = list(names)
        values = np.asarray(values, dtype=float)
        if values.ndim != 2 or values.shape[1] != len(names):
            raise InvalidMessage('length_mismatch', f'{len(names)} names but positions of '
                                 f'shape {values.shape}')
        take = self._take_for(names)
        if take is None:
            raise InvalidMessage('no_known_names', f'none of the joints {self.names} in '
                                 f'{names}')
        q = values[:, take]
        if not np.isfinite(q).all():
            bad = q[~np.isfinite(q).all(axis=1)][0]
            raise InvalidMessage('non_finite', f'non-finite joint positions {bad.tolist()}')
        return q

    def _take_for(self, names: list) -> Optional[np.ndarray]:
        """Return the mapping of `names` (kept while they repeat), or refuse them."""
        if names != self._seen:
            self._take = self._mapping(names)
            self._seen = names
        return self._take

    def _mapping(self, names: list) -> Optional[np.ndarray]:
        """Return where the node's joints are in `names` (None: none of them), or refuse."""
        if len(set(names)) != len(names):
            raise InvalidMessage('duplicate_names', f'names {names} repeat a joint')
        where = {n: i for i, n in enumerate(names) if n in self.index}
        if not where:
            return None
        if len(where) != len(self.names):
            missing = [n for n in self.names if n not in where]
            raise InvalidMessage('missing_names', f'missing joints {missing}')
        return np.array([where[n] for n in self.names], dtype=np.intp)

    def positions(self, names: Sequence[str], values: Sequence[float]) -> np.ndarray:
        """
        Return positions in the node's joint order from (names, values), or InvalidMessage.

        As `select`, but a message naming none of the node's joints is refused
        (`no_known_names`): for commands and queries, which are addressed to this node.
        """
        q = self.select(names, values)
        if q is None:
            raise InvalidMessage('no_known_names', f'none of the joints {self.names} in '
                                 f'{list(names)}')
        return q

    def joint_state(self, msg) -> np.ndarray:
        """Return the positions of a sensor_msgs/JointState in the node's joint order."""
        return self.positions(msg.name, msg.position)


def check_range(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, margin: float) -> None:
    """
    Refuse joint positions more than `margin` outside [lower, upper] (InvalidMessage).

    The learners extrapolate polynomially outside the joint ranges: one joint state at 1000
    rad would wreck the model, one at 1e60 rad would fill it with NaN.
    """
    # Python floats: one joint state per message, where NumPy's per-call cost is the work.
    values = q.tolist()
    if any(x < lo - margin or x > hi + margin
           for x, lo, hi in zip(values, lower.tolist(), upper.tolist())):
        raise InvalidMessage('out_of_range', f'joint positions {values} more than '
                             f'{margin:g} rad outside the joint ranges')


def check_pose(msg, frame_id: str, quaternion_tolerance: float) -> np.ndarray:
    """
    Return the (4, 4) transform of a geometry_msgs/PoseStamped, or raise InvalidMessage.

    The frame must be `frame_id`; position and quaternion must be finite and the quaternion
    of unit norm within `quaternion_tolerance` (it is then normalised exactly).
    """
    if msg.header.frame_id != frame_id:
        raise InvalidMessage('wrong_frame',
                             f'frame_id {msg.header.frame_id!r}, expected {frame_id!r}')
    # Python floats: one pose per message, where NumPy's per-call cost is most of the work.
    p, o = msg.pose.position, msg.pose.orientation
    position = (float(p.x), float(p.y), float(p.z))
    quat = (float(o.x), float(o.y), float(o.z), float(o.w))
    if not all(map(math.isfinite, position + quat)):
        raise InvalidMessage('non_finite', 'non-finite pose values')
    if max(map(abs, position)) > MAX_POSITION:
        raise InvalidMessage('position_out_of_bounds',
                             f'position {list(position)} beyond {MAX_POSITION:g} m')
    norm = math.sqrt(sum(c * c for c in quat))
    if abs(norm - 1.0) > quaternion_tolerance:
        raise InvalidMessage('non_unit_quaternion', f'quaternion norm {norm:.6g}')
    return matrix_of_pose_floats(position, quat)


class Rejections:
    """
    Counts of refused messages by reason, summarised once per status period.

    One counter per node, so the status reports the same keys whatever refused the message
    (a check, the pairing, a query).  Counting is all a refusal costs: nothing is logged per
    message (rclpy's throttled logger inspects the caller's frame on every call, ~170 us even
    when it stays silent, more than the rest of a joint state's path); the node logs
    `summary()` from its status timer instead.
    """

    def __init__(self):
        self.by_reason: Dict[str, int] = {}
        self._summarised: Dict[str, int] = {}
        self._latest: Dict[str, str] = {}

    def __call__(self, what: str, exc: InvalidMessage) -> None:
        """Count `exc` (a refused `what`); keep it as the latest example of its reason."""
        self.by_reason[exc.reason] = self.by_reason.get(exc.reason, 0) + 1
        self._latest[exc.reason] = f'{what} ({exc.detail})'

    @property
    def total(self) -> int:
        """All refused messages."""
        return sum(self.by_reason.values())

    def values(self) -> Dict[str, int]:
        """Status values: one `rejected_<reason>` key per reason seen, sorted."""
        return {rejected_key(k): v for k, v in sorted(self.by_reason.items())}

    def summary(self) -> Optional[str]:
        """
        Return one line on the refusals since the last call, or None when there were none.

        Each reason with its new count, its total and its latest example, e.g. `ignored 3
        messages: out_of_range 3 (5 so far; latest joint_states (joint positions ...))`.
        """
        new = {k: v - self._summarised.get(k, 0) for k, v in sorted(self.by_reason.items())}
        new = {k: v for k, v in new.items() if v}
        if not new:
            return None
        self._summarised = dict(self.by_reason)
        parts = [f'{k} {v} ({self.by_reason[k]} so far; latest {self._latest[k]})'
                 for k, v in new.items()]
        return f'ignored {sum(new.values())} messages: ' + ', '.join(parts)
