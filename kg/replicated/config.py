"""How a replica is configured, and how to restrict who may write to the graph.

The defaults (graph name, endpoint), the checks on names and endpoints, :func:`write_acl`
and :func:`from_options` (the replica command-line style options ask for, or none: what
``neck run --kg-name ...`` uses). Pure - no Zenoh import - so tools can build
configurations without opening anything.

Rules a user must know (the reasons: docs/design.md, "Knowledge graph"):

* With no ``listen`` and no ``connect`` a replica listens on loopback at
  :data:`DEFAULT_ENDPOINT` and on a loopback port of its own, and connects to
  :data:`DEFAULT_ENDPOINT`; given either, only what is given is used. Listening beyond
  loopback takes ``allow_remote=True``.
* A peer that reaches a replica can move the robot's head: exposing the graph takes
  authentication (``transport/auth/usrpwd`` or TLS with client certificates), an
  ``access_control`` from :func:`write_acl` for the peers that may only watch, and the
  same rules on every trusted replica.
* A replica enables Zenoh's admin space (to learn where it really listens) and, unless its
  ``zenoh_config`` enables an ``access_control`` of its own, one that denies peers'
  queries on ``@/**`` (rule ``kg-no-remote-admin``). A config with its own section is left
  as it is: add to each of its policies the rule ``{"id": ..., "permission": "deny",
  "flows": ["ingress"], "messages": ["query"], "key_exprs": ["@/**"]}`` to hide the admin
  space from those subjects; peers matching none of its subjects can still read it.
"""

from __future__ import annotations

import socket
from collections.abc import Mapping, Sequence
from typing import Any

from ..errors import InvalidValue

__all__ = ["DEFAULT_NAME", "DEFAULT_ENDPOINT", "check_name", "is_loopback", "free_endpoint", "write_acl",
           "from_options"]

DEFAULT_NAME = "neck"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
_LOCAL_HOSTS = ("127.0.0.1", "localhost", "[::1]")
_LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe", "vsock")


def check_name(name: Any) -> str:
    """A graph name: one or more key-expression chunks, no wildcards."""
    if (not isinstance(name, str) or not name or name.startswith("/") or name.endswith("/")
            or "//" in name or any(ch in name for ch in "*$#?@ ")):
        raise InvalidValue(f"a graph name is one or more '/'-separated words without "
                           f"wildcards, '$', '#', '?', '@' or spaces; got {name!r}", where="name")
    return name


def is_loopback(endpoint: str) -> bool:
    """True for an endpoint only this machine can reach (loopback address or local socket)."""
    proto, _, rest = endpoint.partition("/")
    if proto in _LOCAL_PROTOCOLS:
        return True
    address = rest.split("#", 1)[0]
    if address.startswith("["):
        host = address.split("]", 1)[0] + "]"
    else:
        host = address.rsplit(":", 1)[0]
    return host in _LOCAL_HOSTS


def free_endpoint(host: str = "127.0.0.1") -> str:
    """``tcp/HOST:PORT`` with a port that was free a moment ago (the kernel's pick)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


def write_acl(name: str = DEFAULT_NAME, *, readers: Mapping[str, Sequence[str]],
              default: str = "allow") -> dict[str, Any]:
    """An ``access_control`` section that makes the graph read-only for ``readers``.

    ``readers`` maps a Zenoh ACL subject attribute to values: ``{"usernames":
    ["viewer"]}``, ``{"cert_common_names": ["laptop"]}``, ``{"interfaces": ["wlan0"]}``.
    Those peers may subscribe and query (watch the graph); their puts, deletes and query
    replies on ``NAME/kg/**`` are dropped on arrival. Put the result under
    ``"access_control"`` in every trusted replica's Zenoh config.
    """
    check_name(name)
    allowed = {"usernames", "cert_common_names", "interfaces", "zids", "link_protocols"}
    if not readers or set(readers) - allowed:
        raise InvalidValue(f"readers maps some of {sorted(allowed)} to lists of values, got {readers!r}",
                           where="readers")
    if default not in ("allow", "deny"):
        raise InvalidValue(f"default must be 'allow' or 'deny', got {default!r}", where="default")
    return {
        "enabled": True,
        "default_permission": default,
        "rules": [{"id": "kg-no-writes", "permission": "deny", "flows": ["ingress"],
                   "messages": ["put", "delete", "reply"], "key_exprs": [f"{name}/kg/**"]}],
        "subjects": [{"id": "kg-readers", **{k: list(v) for k, v in readers.items()}}],
        "policies": [{"rules": ["kg-no-writes"], "subjects": ["kg-readers"]}],
    }


def from_options(name: str | None = None, *, listen: Sequence[str] | None = None,
                 connect: Sequence[str] | None = None, scouting: bool = False,
                 allow_remote: bool = False, zenoh_config: Any = None, **options: Any) -> Any:
    """The replica that command-line style options describe, or ``None`` if none is asked for.

    ``name`` is the graph to join; ``None`` (with no other option) means "no replicated
    graph": the caller uses an in-process :class:`kg.Graph`. ``listen`` / ``connect``
    are lists of endpoints as repeated flags give them (``None``: not given, the
    zero-configuration defaults); ``scouting``, ``allow_remote``, ``zenoh_config`` (a
    JSON5 file) and ``options`` go to :class:`kg.replicated.ReplicatedGraph`, which
    joins the peers before this returns.

    Raises :class:`kg.InvalidValue` for options that make no sense together (a network
    option without a name, an empty endpoint) or that the replica refuses (a bad name,
    a non-loopback ``listen`` without ``allow_remote``, a missing config file), before
    anything is opened; ``ImportError`` (saying what to install) without Zenoh;
    ``ConnectionError`` if the Zenoh session cannot open.
    """
    given = [flag for flag, value in (("listen", listen), ("connect", connect),
                                      ("scouting", scouting), ("allow_remote", allow_remote),
                                      ("zenoh_config", zenoh_config))
             if value is not None and value is not False]
    if name is None:
        if given:
            raise InvalidValue(f"{', '.join(given)} {'needs' if len(given) == 1 else 'need'} a "
                               "graph name (the replicated graph to join)", where="name")
        return None
    check_name(name)
    for where, endpoints in (("listen", listen), ("connect", connect)):
        if endpoints is not None and (isinstance(endpoints, str) or not all(
                isinstance(e, str) and e.strip() for e in endpoints)):
            raise InvalidValue(f"{where} is a list of endpoints such as {DEFAULT_ENDPOINT!r}, "
                               f"got {endpoints!r}", where=where)
    from .graph import ReplicatedGraph

    return ReplicatedGraph(name, listen=None if listen is None else list(listen),
                           connect=None if connect is None else list(connect),
                           scouting=scouting, allow_remote=allow_remote,
                           zenoh_config=zenoh_config, **options)
