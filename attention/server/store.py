"""The attention server's points and their epochs, kept as numpy columns.

:class:`PointStore` holds the points by id in arrival order with their epochs, arrival
numbers, arrival times and the per-frame row groups the server resolves through the graph. Columns are
rebuilt only when the set changes (``version`` counts the changes); between rebuilds the
epoch column is authoritative, so crediting is an array write. A new point joins the
round it is given; a point sent again (same id) keeps its epoch and arrival number and
takes the new frame and position.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ..points import AttentionPoint, selector_matches

__all__ = ["PointStore"]


class PointStore:
    def __init__(self) -> None:
        self._points: dict[str, AttentionPoint] = {}
        self._seq: dict[str, int] = {}
        self._epoch: dict[str, int] = {}
        self._arrived: dict[str, float] = {}     # id -> when it was first added
        self._next_seq = 0
        self.version = 0
        self._built = -1
        self._ids: tuple[str, ...] = ()
        self._index: dict[str, int] = {}
        self._local = np.zeros((0, 3))
        self._seq_col = np.zeros(0, dtype=np.int64)
        self._epoch_col = np.zeros(0, dtype=np.int64)
        self._arrived_col = np.zeros(0)
        self._groups: list[tuple[str, np.ndarray]] = []
        self._frames: tuple[str, ...] = ()
        self._frame_index = np.zeros(0, dtype=np.intp)

    # -- changes ----------------------------------------------------------------

    def add(self, points: Iterable[AttentionPoint], join_epoch: int,
            now: float = 0.0) -> tuple[list[str], list[str]]:
        """Add or replace points (new ones arrive at ``now``); returns (new ids, replaced ids)."""
        self._sync_epochs()
        new, replaced = [], []
        for p in points:
            if p.id in self._points:
                replaced.append(p.id)
            else:
                new.append(p.id)
                self._seq[p.id] = self._next_seq
                self._next_seq += 1
                self._epoch[p.id] = int(join_epoch)
                self._arrived[p.id] = float(now)
            self._points[p.id] = p
        if new or replaced:
            self.version += 1
        return new, replaced

    def remove(self, type: str, instance: str | None = None) -> list[str]:
        """Remove every point of ``type`` (and ``instance``, matched exactly)."""
        self._sync_epochs()
        gone = [pid for pid, p in self._points.items() if selector_matches(p, type, instance)]
        for pid in gone:
            del self._points[pid], self._seq[pid], self._epoch[pid], self._arrived[pid]
        if gone:
            self.version += 1
        return gone

    def credit(self, ids: Iterable[str]) -> list[str]:
        """Increment the epoch of each id present (once per id); returns those credited."""
        self._build()
        done = []
        seen = set()
        for pid in ids:
            i = self._index.get(pid)
            if i is not None and pid not in seen:
                seen.add(pid)
                self._epoch_col[i] += 1
                done.append(pid)
        return done

    def lift(self, rows: np.ndarray, epoch: int) -> None:
        """Raise the epochs of ``rows`` to at least ``epoch`` (a point that came back)."""
        self._build()
        self._epoch_col[rows] = np.maximum(self._epoch_col[rows], epoch)

    # -- columns ----------------------------------------------------------------

    def _sync_epochs(self) -> None:
        # The epoch column is authoritative between rebuilds; fold it back first.
        if self._built == self.version:
            for pid, e in zip(self._ids, self._epoch_col.tolist()):
                self._epoch[pid] = e

    def _build(self) -> None:
        if self._built == self.version:
            return
        ids = tuple(self._points)
        self._ids = ids
        self._index = {pid: i for i, pid in enumerate(ids)}
        pts = [self._points[pid] for pid in ids]
        self._local = np.array([p.xyz for p in pts], dtype=float).reshape(-1, 3)
        self._seq_col = np.array([self._seq[pid] for pid in ids], dtype=np.int64)
        self._epoch_col = np.array([self._epoch[pid] for pid in ids], dtype=np.int64)
        self._arrived_col = np.array([self._arrived[pid] for pid in ids], dtype=float)
        groups: dict[str, list[int]] = {}
        for i, p in enumerate(pts):
            groups.setdefault(p.frame, []).append(i)
        self._groups = [(f, np.array(rows, dtype=np.intp)) for f, rows in groups.items()]
        self._frames = tuple(groups)
        slot = {f: k for k, f in enumerate(self._frames)}
        self._frame_index = np.array([slot[p.frame] for p in pts], dtype=np.intp)
        self._built = self.version

    @property
    def ids(self) -> tuple[str, ...]:
        self._build()
        return self._ids

    @property
    def local(self) -> np.ndarray:
        self._build()
        return self._local

    @property
    def seq(self) -> np.ndarray:
        self._build()
        return self._seq_col

    @property
    def arrived(self) -> np.ndarray:
        """When each point was first added (the clock's time)."""
        self._build()
        return self._arrived_col

    @property
    def epoch(self) -> np.ndarray:
        self._build()
        return self._epoch_col

    @property
    def groups(self) -> Sequence[tuple[str, np.ndarray]]:
        """(frame, rows) for every frame that holds points."""
        self._build()
        return self._groups

    @property
    def frames(self) -> tuple[str, ...]:
        """The distinct frames of the points, in first-arrival order."""
        self._build()
        return self._frames

    @property
    def frame_index(self) -> np.ndarray:
        """Per row, the index of its frame in :attr:`frames`."""
        self._build()
        return self._frame_index

    def index(self, pid: str) -> int | None:
        self._build()
        return self._index.get(pid)

    def get(self, pid: str) -> AttentionPoint | None:
        return self._points.get(pid)

    def epoch_of(self, pid: str) -> int | None:
        i = self.index(pid)
        return None if i is None else int(self._epoch_col[i])

    def __len__(self) -> int:
        return len(self._points)

    def __contains__(self, pid: object) -> bool:
        return pid in self._points
