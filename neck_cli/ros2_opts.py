"""``--ros2`` and its flags, for ``neck run`` and ``neck kg serve``.

    --ros2 [--ros2-connect EP]... [--ros2-name NAME] [--ros2-namespace NS]
           [--ros2-allow-remote] [--ros2-config FILE] [--ros2-attachments {current,named}]
           [--ros2-humble]

:func:`add_ros2_options` adds them; :func:`check_ros2` says what is wrong before anything
opens (exit 2): a ``--ros2-*`` flag without ``--ros2``, the ``ros2`` extra not installed
(naming it), a bad node name or namespace, a non-loopback endpoint without
``--ros2-allow-remote`` (``neck kg serve`` has one ``--allow-remote`` for both), a bad
``ROS_DOMAIN_ID``. :func:`open_ros2` makes the :class:`neck_ros2.Ros2Node`;
:func:`head_on_ros2` adds a run's head to it (:func:`run_on_ros2`: all ``neck run``
needs), :func:`close_ros2` closes it and says what went out.
"""

from __future__ import annotations

import argparse
import importlib.util
from typing import Any

EXTRA = "ros2"
_MODULES = ("rosbags", "xxhash", "zenoh")


def add_ros2_options(p: argparse.ArgumentParser, *, allow_remote: bool = True) -> None:
    g = p.add_argument_group(
        "ROS 2 (rmw_zenoh)",
        "be a ROS 2 node on the ROS machine's Zenoh router, without ROS installed "
        "(needs the ros2 extra: pip install -e '.[ros2]' from the checkout)")
    g.add_argument("--ros2", action="store_true",
                   help="publish the head and share the graph with ROS 2 (ROS_DOMAIN_ID is "
                        "honoured)")
    g.add_argument("--ros2-connect", action="append", metavar="EP",
                   help="the ROS machine's Zenoh router (repeatable; default "
                        "tcp/127.0.0.1:7447, rmw_zenoh's)")
    g.add_argument("--ros2-name", default=None, metavar="NAME",
                   help="the ROS node's name (default neck)")
    g.add_argument("--ros2-namespace", default=None, metavar="NS",
                   help="the ROS node's namespace (default /)")
    if allow_remote:
        g.add_argument("--ros2-allow-remote", action="store_true",
                       help="permit a non-loopback --ros2-connect endpoint (restrict writers "
                            "first: whoever reaches it can move the head)")
    g.add_argument("--ros2-config", metavar="FILE",
                   help="Zenoh JSON5 config applied first (authentication, access control)")
    g.add_argument("--ros2-attachments", choices=("current", "named"), default=None,
                   help="attachment layout: current (rmw_zenoh Jazzy >= 0.2.4, Humble >= "
                        "0.1.2, Kilted, Rolling >= 0.6.0; default) or named (the releases "
                        "before)")
    g.add_argument("--ros2-humble", action="store_true",
                   help="write TypeHashNotSupported where the type hash goes, as rmw_zenoh "
                        "on Humble does")


_FLAGS = {"connect": "--ros2-connect", "listen": "--ros2-connect", "node name": "--ros2-name",
          "namespace": "--ros2-namespace", "zenoh_config": "--ros2-config",
          "ROS_DOMAIN_ID": "ROS_DOMAIN_ID", "layout": "--ros2-attachments"}


def _allow_remote(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "ros2_allow_remote", False) or getattr(args, "allow_remote", False))


def check_ros2(args: argparse.Namespace) -> str | None:
    """What is wrong with the ROS 2 flags (exit 2), or ``None``."""
    given = [flag for flag, value in (
        ("--ros2-connect", args.ros2_connect), ("--ros2-name", args.ros2_name),
        ("--ros2-namespace", args.ros2_namespace), ("--ros2-config", args.ros2_config),
        ("--ros2-attachments", args.ros2_attachments), ("--ros2-humble", args.ros2_humble),
        ("--ros2-allow-remote", getattr(args, "ros2_allow_remote", False)))
        if value not in (None, False)]
    if not args.ros2:
        return f"{', '.join(given)} needs --ros2" if given else None
    for module in _MODULES:
        if importlib.util.find_spec(module) is None:
            return (f"--ros2: {module} is not installed: install the optional extra with "
                    f"pip install -e '.[{EXTRA}]' from the checkout")
    from neck_ros2 import wire
    from neck_ros2.session import build_config, domain_from_env

    try:
        wire.check_node_name(args.ros2_name or "neck")
        wire.check_namespace(args.ros2_namespace or "/")
        domain_from_env()
        build_config(args.ros2_connect, None, _allow_remote(args), args.ros2_config)
    except wire.WireError as exc:
        message = str(exc).split(": ", 1)[-1]
        if exc.where in ("connect", "listen") and "explicitly" in message:
            flag = "--ros2-allow-remote" if hasattr(args, "ros2_allow_remote") else \
                "--allow-remote"
            message = message.replace("allow remote endpoints explicitly",
                                      f"pass {flag}")
        return f"{_FLAGS.get(exc.where, '--ros2')}: {message}"
    return None


def open_ros2(args: argparse.Namespace) -> Any:
    """The :class:`neck_ros2.Ros2Node` the flags describe (checked by :func:`check_ros2`)."""
    from neck_ros2.node import Ros2Node

    return Ros2Node(args.ros2_name or "neck", args.ros2_namespace or "/",
                    connect=args.ros2_connect, allow_remote=_allow_remote(args),
                    zenoh_config=args.ros2_config, layout=args.ros2_attachments or "current",
                    type_hashes=not args.ros2_humble)


def describe(ros: Any) -> str:
    """The line a command prints about its ROS 2 node."""
    n = ros.node
    where = ", ".join(ros.session.connect)
    return (f"ROS 2 node {n.namespace.rstrip('/')}/{n.name} on domain {n.domain} via {where}")


def head_on_ros2(ros: Any, config: Any, graph: Any, robot: str,
                 stamp_offset_s: float) -> tuple[Any, list[Any]]:
    """Publish a run's head on ``ros`` and share its graph: the attention listener and the
    tick hooks (the scene's boxes for the markers, the graph's frames on ``/tf``) the run
    adds."""
    from neck_ros2.graph_tf import GraphFrames
    from recording.attention_feed import SceneWatch

    listener = ros.attention_listener(config, stamp_offset_s=stamp_offset_s)
    ros.bridge_graph(graph)
    head = ros.head
    return listener, [SceneWatch(graph, robot, head.put),
                      GraphFrames(graph, head.encoder.geometry, head.put)]


def run_on_ros2(args: argparse.Namespace, config: Any, clock: Any, graph: Any, robot: str,
                listeners: list[Any], hooks: list[Any], *, start: dict[str, Any]) -> Any:
    """``neck run --ros2``: the node, its listener and hooks added to the run's, the
    run's START (``start``, the recording's description) on ``/neck/run_info``, its line
    on stderr. Stamped as the recording stamps: simulated time, else wall time."""
    import sys
    import time

    from recording.records import RunInfo

    ros = open_ros2(args)
    now = clock.now()
    simulated = bool(getattr(clock, "simulated", False))
    offset = 0.0 if simulated else time.time() - now
    listener, more = head_on_ros2(ros, config, graph, robot, offset)
    listeners.append(listener)
    hooks.extend(more)
    ros.head.put(RunInfo(now, "start", {"command": "run",
                                        "clock": "simulated" if simulated else "real",
                                        "stamp_offset_s": offset, "head": config.to_dict(),
                                        **start}))
    print(f"neck run: {describe(ros)}", file=sys.stderr, flush=True)
    return ros


def close_ros2(ros: Any, command: str, now: float | None = None,
               end: dict[str, Any] | None = None) -> tuple[dict[str, Any], bool]:
    """Close ``ros`` (``end``, a run's END description at ``now``, and what is queued go
    out first); its stats, and False if the graph bridge or the publisher had stopped.
    Says on stderr what was sent and what was lost."""
    import sys

    if end is not None and ros.head is not None and now is not None:
        from recording.records import RunInfo

        ros.head.put(RunInfo(now, "end", end))
    failed = None
    try:
        ros.check_health()
    except RuntimeError as exc:
        failed = exc
    stats = ros.close()

    def say(text: str) -> None:
        print(f"neck {command}: {text}", file=sys.stderr, flush=True)

    if failed is not None:
        say(f"ROS 2: {failed}")
    topics = stats.get("topics")
    graph = stats.get("graph", {})
    parts = []
    if topics is not None:
        parts.append(f"{sum(topics['sent'].values())} messages on {len(topics['sent'])} topics")
        if topics["dropped"]:
            parts.append(f"{sum(topics['dropped'].values())} records dropped by the queue")
        if topics["error"]:
            say(f"ROS 2: the publisher stopped: {topics['error']}")
    if graph:
        parts.append(f"graph: {graph.get('sent', 0)} updates sent, {graph.get('applied', 0)} "
                     f"applied, {graph.get('rejected', 0) + graph.get('dropped', 0)} "
                     "refused")
    if not stats["connected"]:
        parts = [f"the router at {', '.join(ros.session.connect)} was never reached: "
                 "nothing went out"]
    say("ROS 2: " + "; ".join(parts or ["closed"]))
    return stats, failed is None and not (topics and topics["error"])
