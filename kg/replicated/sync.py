"""Keeping a replica in step with its peers: publishing, receiving, anti-entropy.

:class:`Replicator` bridges a :class:`kg.replicated.ReplicatedGraph` and its transport
and runs the replica's one thread. Zenoh's callbacks only queue what arrives; the thread
decodes and merges messages one by one (so subscribers never run on Zenoh's threads),
after the constructor has joined the peers' state, and runs the anti-entropy rounds. The
rules: a message that does not decode is dropped, counted and reported at most once per
peer per minute; the thread dying of anything else is recorded in :attr:`Replicator.failed`
for the graph to report, never left to run on blind. How the rounds work:
docs/design.md, "Knowledge graph".
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from . import codec
from .throttle import LogThrottle

__all__ = ["Replicator"]

logger = logging.getLogger("kg.replicated")

# A message or reply as it arrived: (origin, payload), the origin being the replica id
# the sender's key expression names (NAME/kg/ops/<id>, NAME/kg/state/<id>).
Arrival = tuple[str, bytes]

_STOP = object()


class Replicator:
    def __init__(self, graph: Any, transport: Any, *, join_timeout: float = 3.0,
                 sync_interval: float = 2.0, query_timeout: float = 2.0):
        if not (join_timeout >= 0 and sync_interval > 0 and query_timeout > 0):
            raise ValueError("join_timeout must be >= 0, sync_interval and query_timeout > 0")
        self.graph = graph
        self.transport = transport
        self.join_timeout = join_timeout
        self.sync_interval = sync_interval
        self.query_timeout = query_timeout
        self.peers: set[str] = set()
        self.rounds = 0
        self.repairs = 0  # rounds that found a difference and fetched buckets
        self.rejected = 0  # messages that did not decode
        self.failed: BaseException | None = None  # what ended the thread, if not close()
        self._throttle = LogThrottle(logger)
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._deferred: list = []  # control items taken from the inbox early (see _catch_up)
        self._closed = False
        self._peer_seen = threading.Event()
        self._peers_lock = threading.Lock()  # Zenoh's threads change the set, users read it

    # -- life cycle -----------------------------------------------------------------

    def start(self) -> None:
        """Open the transport, fetch the peers' state, then start the thread."""
        self.transport.open(self)
        try:
            if self.join_timeout > 0:
                if self.transport.expect_peers:
                    # A peer's liveliness token is declared after its queryable, so
                    # once the token is here the state query reaches it.
                    self._peer_seen.wait(self.join_timeout)
                self._merge(self.transport.states(None, None, timeout=self.join_timeout))
            self._thread = threading.Thread(target=self._guarded_run, daemon=True,
                                            name=f"kg-replica-{self.graph.replica_id}")
            self._thread.start()
        except BaseException:
            self.transport.close()
            raise

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        # Session first: no callback can queue anything after this.
        self.transport.close()
        self._inbox.put(_STOP)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()

    # -- the sink face (Zenoh's threads) ----------------------------------------------

    def on_message(self, payload: bytes, origin: str) -> None:
        self._inbox.put(("msg", origin, payload))

    def on_peer(self, replica: str, alive: bool) -> None:
        with self._peers_lock:
            if alive:
                self.peers.add(replica)
            else:
                self.peers.discard(replica)
        if alive:
            self._peer_seen.set()
            self._inbox.put(("peer", replica))

    def peer_ids(self) -> list[str]:
        with self._peers_lock:
            return sorted(self.peers)

    def digest_reply(self) -> bytes:
        return codec.encode_digest(self.graph.replica_id, self.graph._digest())

    def state_reply(self, buckets: list[int] | None) -> bytes:
        return codec.encode(self.graph.replica_id, self.graph._state_deltas(buckets))

    # -- publishing (the mutating thread) -------------------------------------------------

    def publish(self, deltas: list[tuple]) -> None:
        if not self._closed:
            self.transport.publish(codec.encode(self.graph.replica_id, deltas))

    def sync(self, timeout: float | None = None) -> bool:
        """Run an anti-entropy round with every peer now; False if it did not finish in time."""
        if self._closed or self.failed is not None:
            return False
        done = threading.Event()
        self._inbox.put(("sync", done))
        deadline = None if timeout is None else time.monotonic() + timeout
        # In slices: a thread that dies meanwhile never sets the event.
        while not done.wait(0.1 if deadline is None else max(0.0, min(0.1, deadline - time.monotonic()))):
            if self.failed is not None or (deadline is not None and time.monotonic() >= deadline):
                return False
        return True

    # -- the thread ---------------------------------------------------------------------

    def _take(self, timeout: float) -> list:
        """What has queued up (waiting up to ``timeout`` for the first item)."""
        items, self._deferred = self._deferred, []
        if not items:
            try:
                items.append(self._inbox.get(timeout=timeout))
            except queue.Empty:
                return []
        while len(items) < 10_000:
            try:
                items.append(self._inbox.get_nowait())
            except queue.Empty:
                break
        return items

    def _guarded_run(self) -> None:
        try:
            self._run()
        except BaseException as exc:
            self.failed = exc
            logger.critical("kg replica %s: the merging thread died; this replica no longer "
                            "follows its peers", self.graph.replica_id, exc_info=True)

    def _run(self) -> None:
        next_round = time.monotonic() + self.sync_interval
        while True:
            items = self._take(max(0.0, next_round - time.monotonic()))
            if not items:
                self._round(None)
                next_round = time.monotonic() + self.sync_interval
                continue
            self._merge([(i[1], i[2]) for i in items if isinstance(i, tuple) and i[0] == "msg"])
            waiters = [i[1] for i in items if isinstance(i, tuple) and i[0] == "sync"]
            if any(i is _STOP for i in items):
                for w in waiters:
                    w.set()
                return
            if waiters:
                self._round(None)
                next_round = time.monotonic() + self.sync_interval
                for w in waiters:
                    w.set()
            else:
                for replica in sorted({i[1] for i in items if isinstance(i, tuple) and i[0] == "peer"}):
                    self._round(replica)

    def _catch_up(self) -> None:
        """Merge the messages that are already here (control items wait their turn)."""
        items = self._take(0.0)
        self._merge([(i[1], i[2]) for i in items if isinstance(i, tuple) and i[0] == "msg"])
        self._deferred = [i for i in items if not (isinstance(i, tuple) and i[0] == "msg")]

    def _merge(self, arrivals: list[Arrival]) -> None:
        # Each message in its own step, as it was made at its origin.
        for origin, payload in arrivals:
            try:
                deltas = codec.decode(payload)[1]
            except codec.CodecError as exc:
                self._rejected(origin, exc, "message")
                continue
            if deltas:
                self.graph._receive(deltas)

    def _rejected(self, origin: str, exc: codec.CodecError, what: str) -> None:
        self.rejected += 1
        self._throttle.warn(origin, f"kg replica {self.graph.replica_id}: dropped a malformed "
                            f"{what}", exc)

    def _round(self, replica: str | None) -> None:
        if self._closed:
            return
        self.rounds += 1
        for origin, payload in self._ask(self.transport.digests, replica):
            try:
                peer, digest = codec.decode_digest(payload)
            except codec.CodecError as exc:
                self._rejected(origin, exc, "digest")
                continue
            buckets = self.graph._diff_buckets(digest)
            if buckets:
                states = self._ask(self.transport.states, peer, buckets)
                # The peer's messages sent before its reply are queued by now: merge them
                # first, so that subscribers see those changes one by one and the state
                # only fills in what was really missed.
                self._catch_up()
                if states and self.graph._diff_buckets(digest):
                    self.repairs += 1
                    self._merge(states)

    def _ask(self, query: Callable[..., list[Arrival]], *args: Any) -> list[Arrival]:
        """The replies of one transport query; none if the network failed (the next
        round asks again). A failure to merge them is not caught: it is a bug."""
        try:
            return query(*args, timeout=self.query_timeout)
        except Exception as exc:
            if not self._closed:
                self._throttle.warn("the network", f"kg replica {self.graph.replica_id}: an "
                                    "anti-entropy query failed", exc, exc_info=True)
            return []
