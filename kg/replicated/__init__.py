"""kg.replicated: the knowledge graph shared by several processes and machines, on Zenoh.

Each process holds a full replica behind the ordinary :class:`kg.Graph` interface
(queries, frames and subscriptions are local and cost what they cost in a plain
graph); local changes are published, peers' changes are merged, and a replica that
starts late or comes back after a partition fetches what it missed::

    from kg.replicated import ReplicatedGraph
    with ReplicatedGraph("neck", connect=["tcp/127.0.0.1:7447"]) as graph:
        graph.add_edge("robot", "table_1", "want_see")   # every replica sees it

Modules: :mod:`.crdt` (the merge rules, the cases they decide, pure), :mod:`.hlc`
(the stamps' clock), :mod:`.digest` (the state's fingerprint for anti-entropy),
:mod:`.codec` (the wire format, decoded with limits), :mod:`.graph` (``ReplicatedGraph``:
the CRDT state and the view users read), :mod:`.reconcile` (bringing the view to the
state), :mod:`.sync` (publishing, receiving, anti-entropy), :mod:`.transport` (the Zenoh
session, the only module that imports ``zenoh``), :mod:`.config` (defaults, endpoints,
access control).

Importing this package does not need Zenoh (the CRDT and detached replicas work
without it); opening a networked replica does: ``pip install -e '.[zenoh]'`` from the checkout.
"""

from .config import DEFAULT_ENDPOINT, DEFAULT_NAME, from_options, write_acl
from .graph import ReplicaFailed, ReplicatedGraph

__all__ = ["ReplicatedGraph", "ReplicaFailed", "from_options", "write_acl", "DEFAULT_NAME", "DEFAULT_ENDPOINT"]
