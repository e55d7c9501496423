"""Pose math and the frame tree behind ``Graph.transform()``.

Rotation conversions (roll/pitch/yaw about the fixed axes X-Y-Z as ROS ``setRPY``,
quaternions ``(x, y, z, w)``), rigid 4x4 matrices and their inverses, and
:class:`FrameTree`, the forest of transform edges with its lookup cache. Conventions
(ROS): the edge ``A -> B`` holds the pose of B in A, so its matrix ``T_A_B`` maps points
expressed in B into A; ``lookup(a, b)`` returns ``T_b_a``. The cache keeps one invariant
(a cached frame has all its ancestors cached; docs/design.md, "Knowledge graph").
Nothing here is thread-safe on its own: the graph's lock guards it.
"""

from __future__ import annotations

import builtins
import math
from collections.abc import Iterator, Sequence

import numpy as np

from .errors import FrameError, FrameLoop

__all__ = [
    "FrameTree",
    "rpy_to_matrix",
    "quat_to_matrix",
    "matrix_to_rpy",
    "matrix_to_quat",
    "homogeneous",
    "invert",
    "pose_matrices",
]

# Shared, read-only: cached entries are never modified in place, every lookup
# returns a fresh product.
_IDENTITY = np.identity(4)
_IDENTITY.flags.writeable = False


def _rpy_rows(roll: float, pitch: float, yaw: float) -> list[list[float]]:
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def _quat_rows(x: float, y: float, z: float, w: float) -> list[list[float]]:
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0.0:
        raise ValueError("zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3x3 rotation R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (fixed axes X, then Y, then Z)."""
    return np.array(_rpy_rows(roll, pitch, yaw))


def quat_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """3x3 rotation of the quaternion (x, y, z, w); it is normalised first."""
    return np.array(_quat_rows(x, y, z, w))


def pose_matrices(xyz: Sequence[float], rpy: Sequence[float] | None = None,
                  quat: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(T, T^-1)`` of a pose, read-only, both built straight from floats.

    Done in plain Python and two ``np.array`` calls because a pose is built on every
    ``set_transform`` (a moving frame, each control cycle), and slicing small numpy
    arrays costs more than the arithmetic.
    """
    r = _quat_rows(*quat) if quat is not None else _rpy_rows(*(rpy or (0.0, 0.0, 0.0)))
    x, y, z = xyz
    (a, b, c), (d, e, f), (g, h, i) = r
    # One flat array for both (one allocation); the inverse of (R, t) is (R^T, -R^T t).
    both = np.array([
        a, b, c, x, d, e, f, y, g, h, i, z, 0.0, 0.0, 0.0, 1.0,
        a, d, g, -(a * x + d * y + g * z),
        b, e, h, -(b * x + e * y + h * z),
        c, f, i, -(c * x + f * y + i * z),
        0.0, 0.0, 0.0, 1.0,
    ]).reshape(2, 4, 4)
    both.flags.writeable = False
    return both[0], both[1]


def matrix_to_rpy(r: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw of a rotation (the inverse of :func:`rpy_to_matrix`).

    Pitch is in [-pi/2, pi/2]. Yaw is taken first; roll and pitch then come from
    Rz(yaw)^T R = Ry(pitch) Rx(roll), which stays exact near gimbal lock (pitch =
    +-pi/2), where roll and yaw are not separable and yaw is whatever atan2 gives
    (0 at the lock itself): the angles always rebuild the same matrix.
    """
    r = np.asarray(r, dtype=float)
    yaw = math.atan2(r[1, 0], r[0, 0])
    cy, sy = math.cos(yaw), math.sin(yaw)
    pitch = math.atan2(-r[2, 0], cy * r[0, 0] + sy * r[1, 0])
    roll = math.atan2(sy * r[0, 2] - cy * r[1, 2], cy * r[1, 1] - sy * r[0, 1])
    return roll, pitch, yaw


def matrix_to_quat(r: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    r = np.asarray(r, dtype=float)
    m00, m11, m22 = r[0, 0], r[1, 1], r[2, 2]
    trace = m00 + m11 + m22
    # Pick the largest of the four squared components to divide by, for accuracy.
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    sign = -1.0 if w < 0 else 1.0
    return sign * x / n, sign * y / n, sign * z / n, sign * w / n


def homogeneous(xyz: Sequence[float], rotation: np.ndarray) -> np.ndarray:
    """4x4 matrix of a translation and a 3x3 rotation."""
    m = np.identity(4)
    m[:3, :3] = rotation
    m[:3, 3] = xyz
    return m


def invert(m: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform: (R, t) -> (R^T, -R^T t). Exact, no linalg.inv."""
    rt = m[:3, :3].T
    out = np.empty((4, 4))
    out[:3, :3] = rt
    out[:3, 3] = -(rt @ m[:3, 3])
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


class FrameTree:
    """The forest of transform edges, oriented towards a root per tree, with a cache.

    ``set(s, t, T_s_t, T_t_s)`` adds or updates the edge between two frames (the graph
    passes the stored matrix and its inverse, both computed once per pose);
    ``remove(s, t)`` drops it. Each edge is stored in tree orientation: ``parent[f]``
    and ``up[f] = T_parent_f`` / ``down[f] = T_f_parent``, whatever the direction of
    the graph edge it came from. With ``cache=False`` every lookup composes the chain
    (the benchmark's baseline and the tests' oracle).
    """

    def __init__(self, *, cache: bool = True):
        self._parent: dict[str, str] = {}
        self._up: dict[str, np.ndarray] = {}
        self._down: dict[str, np.ndarray] = {}
        self._children: dict[str, set[str]] = {}
        # frame -> [root, T_root_f, T_f_root or None (computed on first use)]
        self._cache: dict[str, list] = {}
        self.caching = cache

    # -- structure -------------------------------------------------------------

    def root(self, frame: str) -> str:
        parent = self._parent
        while frame in parent:
            frame = parent[frame]
        return frame

    def _ancestors(self, frame: str) -> Iterator[str]:
        yield frame
        parent = self._parent
        while frame in parent:
            frame = parent[frame]
            yield frame

    def linked(self, a: str, b: str) -> bool:
        """True if an edge (in either direction) joins ``a`` and ``b``."""
        return self._parent.get(a) == b or self._parent.get(b) == a

    def check_link(self, source: str, target: str) -> None:
        """Raise :class:`FrameLoop` if a new edge source -> target would close a loop."""
        if source == target or (
            not self.linked(source, target) and self.root(source) == self.root(target)
        ):
            raise FrameLoop(
                f"a transform {source!r} -> {target!r} would close a loop in the frame "
                f"tree ({source!r} and {target!r} are already connected)",
                (source, target),
                where="target",
            )

    def set(self, source: str, target: str, t_s_t: np.ndarray, t_t_s: np.ndarray) -> None:
        parent = self._parent
        if parent.get(target) == source:
            self._up[target], self._down[target] = t_s_t, t_t_s
            self._invalidate(target)
        elif parent.get(source) == target:
            self._up[source], self._down[source] = t_t_s, t_s_t
            self._invalidate(source)
        else:
            self.check_link(source, target)
            # Whichever side gets a new root loses its cached entries, so prefer to
            # hang a lone frame under a tree rather than a tree under a lone frame.
            source_alone = source not in parent and source not in self._children
            if target not in parent and not (source_alone and target in self._children):
                self._attach(target, source, t_s_t, t_t_s)  # target was a root
            elif source not in parent:
                self._attach(source, target, t_t_s, t_s_t)  # source was a root
            else:
                self._reroot(target)
                self._attach(target, source, t_s_t, t_t_s)

    def remove(self, source: str, target: str) -> None:
        parent = self._parent
        if parent.get(target) == source:
            child = target
        elif parent.get(source) == target:
            child = source
        else:
            return
        self._invalidate(child)
        self._detach(child)

    def discard(self, frame: str) -> None:
        """Forget a frame that has no edges left (its node is being removed)."""
        self._cache.pop(frame, None)

    def _attach(self, child: str, parent: str, up: np.ndarray, down: np.ndarray) -> None:
        # child was a root, so its whole tree changes root: drop those entries.
        self._invalidate(child)
        self._parent[child] = parent
        self._up[child] = up
        self._down[child] = down
        self._children.setdefault(parent, set()).add(child)

    def _detach(self, child: str) -> None:
        parent = self._parent.pop(child)
        del self._up[child], self._down[child]
        siblings = self._children[parent]
        siblings.discard(child)
        if not siblings:
            del self._children[parent]

    def _reroot(self, frame: str) -> None:
        """Make ``frame`` the root of its tree by reversing the edges on its root path."""
        path = list(self._ancestors(frame))
        self._invalidate(path[-1])
        links = [(node, self._up[node], self._down[node]) for node in path[:-1]]
        for node, _, _ in links:
            self._detach(node)
        # The old edge parent(node) <- node becomes node <- parent(node): T_node_parent
        # is the old `down`, so the two matrices swap roles.
        for (node, up, down), new_child in zip(links, path[1:]):
            self._parent[new_child] = node
            self._up[new_child] = down
            self._down[new_child] = up
            self._children.setdefault(node, set()).add(new_child)

    def _invalidate(self, frame: str) -> None:
        cache = self._cache
        if frame not in cache:
            return  # by the invariant, no descendant is cached either
        stack = [frame]
        children = self._children
        while stack:
            node = stack.pop()
            if cache.pop(node, None) is not None:
                stack.extend(children.get(node, ()))

    # -- lookups ---------------------------------------------------------------

    def lookup(self, a: str, b: str) -> np.ndarray:
        """T_b_a: the matrix mapping points in frame ``a`` into frame ``b`` (a fresh array)."""
        if a == b:
            return np.identity(4)
        if not self.caching:
            return self.lookup_uncached(a, b)
        cache = self._cache
        ea = cache.get(a) or self._compute(a)
        eb = cache.get(b) or self._compute(b)
        if ea[0] != eb[0]:
            raise _not_connected(a, b)
        t_b_root = eb[2]
        if t_b_root is None:
            t_b_root = eb[2] = invert(eb[1])
        return t_b_root @ ea[1]

    def _compute(self, frame: str) -> list:
        # Only the forward matrices are composed down the path; an inverse is made
        # (in O(1), from the rigid structure) when a frame is first used as the target,
        # which halves the work of refilling a long invalidated chain.
        cache, parent, up = self._cache, self._parent, self._up
        path = []
        node = frame
        while node not in cache:
            p = parent.get(node)
            if p is None:
                cache[node] = [node, _IDENTITY, _IDENTITY]
                break
            path.append(node)
            node = p
        root, t_root = cache[node][0], cache[node][1]
        for node in reversed(path):
            t_root = t_root @ up[node]
            cache[node] = [root, t_root, None]
        return cache[frame]

    def lookup_uncached(self, a: str, b: str) -> np.ndarray:
        """T_b_a composed along the chain a -> common ancestor -> b, touching no cache."""
        if a == b:
            return np.identity(4)
        parent, up, down = self._parent, self._up, self._down
        # T_anc_a for every ancestor of a.
        from_a = {a: _IDENTITY}
        node, t = a, _IDENTITY
        while node in parent:
            t = up[node] @ t
            node = parent[node]
            from_a[node] = t
        node, t_b = b, _IDENTITY
        while node not in from_a:
            if node not in parent:
                raise _not_connected(a, b)
            t_b = t_b @ down[node]
            node = parent[node]
        return t_b @ from_a[node]

    def path(self, a: str, b: str) -> list[str]:
        """Frames on the chain from ``a`` to ``b``, both included."""
        up_a = list(self._ancestors(a))
        index = {f: i for i, f in enumerate(up_a)}
        up_b: list[str] = []
        for node in self._ancestors(b):
            if node in index:
                return up_a[: index[node] + 1] + up_b[::-1]
            up_b.append(node)
        raise _not_connected(a, b)

    # -- introspection (tests, debugging) --------------------------------------

    def links(self) -> builtins.set[frozenset[str]]:
        """The unordered frame pairs joined by an edge."""
        return {frozenset((child, p)) for child, p in self._parent.items()}

    def check_invariants(self) -> None:
        for child, p in self._parent.items():
            assert child in self._children[p], (child, p)
            assert np.allclose(self._up[child] @ self._down[child], _IDENTITY)
        for p, kids in self._children.items():
            assert kids, p
            for child in kids:
                assert self._parent[child] == p, (child, p)
        for frame, (root, t, t_inv) in self._cache.items():
            assert self.root(frame) == root, frame
            assert t_inv is None or np.allclose(t_inv @ t, _IDENTITY), frame
            if frame in self._parent:
                assert self._parent[frame] in self._cache, frame
        seen: builtins.set[str] = set()
        for frame in self._parent:  # acyclic: every walk ends at a root
            walk = set()
            for node in self._ancestors(frame):
                if node in seen:
                    break
                assert node not in walk, frame
                walk.add(node)
            seen |= walk


def _not_connected(a: str, b: str) -> FrameError:
    return FrameError(f"no transform chain joins frame {a!r} and frame {b!r}", (a, b))
