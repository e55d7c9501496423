"""The policy interface of the attention server, and the registry of policies by name.

A policy sees the reachable points (:class:`PointView`), the measured head
(:class:`HeadState`) and the models (:class:`Context`), and answers one fixation
(:class:`Decision`): a pose (or ``None``: stay), the ``targets`` credited after the dwell
if the head arrived and they still exist, ``credit_now`` credited at once without moving
(the paper's rule 3), ``credit_fovea`` (also credit every point seen in the fovea during
the dwell, ``"dwell"``/``True``, or during the move and the dwell, ``"sweep"``) and a
``velocity`` cap. The server applies every decision the same way, whatever policy made
it; a planning policy keeps its state between calls and repairs it from
:meth:`Policy.points_changed`.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..kinematics import HeadModel
from ..movetime import MoveTimeModel
from ..registry import Registry

__all__ = ["PointView", "HeadState", "Context", "Decision", "Policy", "register", "make_policy",
           "policy_names", "POLICIES"]


@dataclass(frozen=True)
class PointView:
    """The reachable points at the start of a cycle, in arrival order (rows aligned).

    ``seq`` is the arrival number (increasing), ``epoch`` how often each was attended in
    its round-numbering, ``xyz`` robot-frame positions, ``pan``/``tilt`` the pose to look
    at for each (:func:`attention.sight.sight`: the in-limits pose nearest the one that
    centres it), ``centre_pan``/``centre_tilt`` the pose that centres each (outside the
    limits for a point seen off-centre; default: ``pan``/``tilt``), ``in_fovea`` whether
    each is in the fovea of the measured pose now, and ``pan_rate``/``tilt_rate`` how fast
    each target pose moved since the previous view (rad/s; zero for static or new points),
    for policies that aim moving points ahead; ``arrived`` when each joined the server
    (None: unknown).
    """

    ids: tuple[str, ...]
    seq: np.ndarray
    epoch: np.ndarray
    xyz: np.ndarray
    pan: np.ndarray
    tilt: np.ndarray
    in_fovea: np.ndarray
    pan_rate: np.ndarray | None = None
    tilt_rate: np.ndarray | None = None
    centre_pan: np.ndarray | None = None
    centre_tilt: np.ndarray | None = None
    arrived: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.ids)
        for name in ("pan_rate", "tilt_rate"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(n))
        if self.centre_pan is None:
            object.__setattr__(self, "centre_pan", self.pan)
        if self.centre_tilt is None:
            object.__setattr__(self, "centre_tilt", self.tilt)

    def __len__(self) -> int:
        return len(self.ids)

    def index(self, pid: str) -> int:
        return self.ids.index(pid)


@dataclass(frozen=True)
class HeadState:
    """The measured head: positions (rad), velocities (rad/s), time of the reading."""

    pan: float
    tilt: float
    pan_velocity: float = 0.0
    tilt_velocity: float = 0.0
    time: float = 0.0


@dataclass
class Context:
    """What a policy may use besides the points: the head model, the move-time metric,
    the server's dwell, the current time, a seeded random generator, whether the
    server follows moving targets (``pursuit``: then aim at where they are, not ahead),
    and ``rest_error``: how far (rad, either joint) the head may come to rest off a goal
    - what the server was told, or the most it measured at the dwells so far - which a
    policy that plans fixations at the fovea's edge must allow for."""

    head: HeadModel
    move_time: MoveTimeModel
    dwell: float
    now: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    pursuit: bool = False
    rest_error: float = 0.0


@dataclass(frozen=True)
class Decision:
    pan: float | None = None
    tilt: float | None = None
    targets: tuple[str, ...] = ()
    credit_now: tuple[str, ...] = ()
    credit_fovea: bool | str = False   # False, True / "dwell", or "sweep"
    dwell: float | None = None         # None: the server's dwell
    velocity: float | None = None      # peak speed of the move, None: the joints' maximum
    note: str = ""
    # The fixations the policy plans after this one, each its point ids (a viewer draws
    # the tour); empty for a policy that does not plan ahead.
    tour: tuple[tuple[str, ...], ...] = ()

    def __post_init__(self) -> None:
        if self.credit_fovea not in (False, True, "dwell", "sweep"):
            raise ValueError(f"credit_fovea must be False, True, 'dwell' or 'sweep', "
                             f"got {self.credit_fovea!r}")
        if (self.pan is None) != (self.tilt is None):
            raise ValueError("give both pan and tilt, or neither (hold)")

    @property
    def moves(self) -> bool:
        return self.pan is not None and self.tilt is not None

    @property
    def credit_mode(self) -> str | None:
        """``None``, ``"dwell"`` or ``"sweep"``."""
        if self.credit_fovea is True:
            return "dwell"
        return self.credit_fovea or None


class Policy(abc.ABC):
    """Chooses the next fixation. Subclasses set ``name`` and implement :meth:`select`."""

    name: ClassVar[str] = ""

    @abc.abstractmethod
    def select(self, view: PointView, state: HeadState, ctx: Context) -> Decision:
        """The next fixation for these (non-empty, reachable) points."""

    def points_changed(self, added: Sequence[str], removed: Sequence[str]) -> None:
        """Points joined or left the server (called before the next :meth:`select`)."""

    def attended(self, ids: Sequence[str]) -> None:
        """The server credited these points."""

    def reset(self) -> None:
        """Forget any state (a new trial)."""


POLICIES: Registry[type[Policy]] = Registry("policy", "name")


def register(cls: type[Policy]) -> type[Policy]:
    """Class decorator: make ``cls`` selectable by ``cls.name``."""
    return POLICIES.register(cls)


def policy_names() -> list[str]:
    return list(POLICIES)


def make_policy(name: str, **options: Any) -> Policy:
    return POLICIES.lookup(name)(**options)


def epoch_order(view: PointView, secondary: np.ndarray) -> np.ndarray:
    """Row indices sorted by epoch, then ``secondary``, then arrival."""
    return np.lexsort((view.seq, secondary, view.epoch))


def rule_three(view: PointView, order: np.ndarray) -> tuple[list[int], int | None]:
    """The paper's lines 13-16: walk ``order``; points already in the fovea are handled
    (credited) until the first one that is not, which is the target.

    Only points at the current minimum epoch are ever credited: the order is epoch-major
    and the walk stops at the first point outside the fovea, so a point of a later round
    is reached only after every point of the earlier round was credited in this walk.
    """
    credited: list[int] = []
    for i in order:
        if view.in_fovea[i]:
            credited.append(int(i))
        else:
            return credited, int(i)
    return credited, None


Selector = Callable[[PointView, HeadState, Context], np.ndarray]
