"""``neck kg serve`` and ``neck kg dump``: a replica of the shared graph, and a look at one.

    neck kg serve [SCENARIO] [--name NAME] [--listen EP]... [--connect EP]... [--scouting]
                  [--zenoh-config FILE] [--allow-remote]
                  [--ros2 [--ros2-connect EP]... [--ros2-name NAME] [--ros2-namespace NS] ...]
    neck kg dump --connect ENDPOINT [--json] [--name NAME] [--timeout S] [--zenoh-config FILE]

``serve`` prints the endpoint peers connect to alone on stdout's first line; a network
failure is exit 1, bad input exit 2 before anything is published (``docs/design.md``,
Command line: neck kg serve and neck kg dump). ``serve --ros2`` also shares the replica
with ROS 2 on ros2_knowledge_graph's ``graph_update`` (:mod:`neck_cli.ros2_opts`; its
``--allow-remote`` covers ``--ros2-connect`` too).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

from neck_cli.common import number_arg, scenario_arg
from neck_cli.exits import EXIT_FAIL, EXIT_OK, EXIT_USAGE

_seconds = number_arg(float, lambda v: v > 0, "{value} must be > 0 s",
                      not_number="is not a number of seconds")


def _network_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--name", default="neck", help="graph name, the Zenoh key prefix (default neck)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="a Zenoh JSON5 config applied first (authentication, access control)")


def _no_subcommand(args) -> int:
    print("neck kg: error: no subcommand given: choose serve or dump (neck kg --help)",
          file=sys.stderr)
    return EXIT_USAGE


def register(subparsers) -> None:
    kg = subparsers.add_parser("kg", help="the shared knowledge graph: serve a replica, dump one",
                               description="The knowledge graph shared over Zenoh.")
    sub = kg.add_subparsers(dest="kg_command", metavar="SUBCOMMAND")
    kg.set_defaults(func=_no_subcommand, _parser=kg)

    serve = sub.add_parser(
        "serve", help="hold a replica of the graph until stopped",
        description="Hold a replica of the graph, optionally seeded with the nodes and edges "
                    "of a scenario or of a kg graph file. Prints the endpoint on the first "
                    "line, serves until SIGINT or SIGTERM.")
    serve.add_argument("scenario", nargs="?", metavar="SCENARIO", type=scenario_arg,
                       help="a kg graph file (kg.save_graph's: top-level keys only schema, "
                            "nodes, edges; read by kg.load_graph), or else a scenario file or "
                            "bundled scene (as for `neck simulate`, validated as simulate "
                            "validates it); its [[nodes]] and [[edges]] are added")
    _network_args(serve)
    serve.add_argument("--listen", action="append", metavar="EP",
                       help="Zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447")
    serve.add_argument("--connect", action="append", metavar="EP",
                       help="Zenoh endpoint of a peer (repeatable)")
    serve.add_argument("--scouting", action="store_true", help="enable Zenoh multicast scouting")
    serve.add_argument("--allow-remote", action="store_true",
                       help="permit listening on non-loopback interfaces, and a non-loopback "
                            "--ros2-connect (restrict writers first)")
    from neck_cli.ros2_opts import add_ros2_options

    add_ros2_options(serve, allow_remote=False)
    serve.set_defaults(func=run_serve, _parser=serve)

    dump = sub.add_parser("dump", help="print the graph a peer holds",
                          description="Join the graph through ENDPOINT, print it, leave.")
    dump.add_argument("--connect", required=True, metavar="ENDPOINT",
                      help="Zenoh endpoint of a replica, e.g. the one `neck kg serve` printed")
    dump.add_argument("--json", action="store_true", help="print the graph's to_dict() as JSON")
    dump.add_argument("--timeout", type=_seconds, default=3.0, metavar="S",
                      help="how long to wait for the peer (default 3 s)")
    _network_args(dump)
    dump.set_defaults(func=run_dump, _parser=dump)


# All a graph file of kg's own (kg.files.save_graph) holds; a scenario must also have
# duration and robot (and may have head, events, clients).
_GRAPH_FILE_KEYS = {"schema", "nodes", "edges"}
_KINDS = ("serve takes a scenario file or bundled scene (as for `neck simulate`) or a kg "
          "graph file (kg.save_graph's: only schema, [[nodes]] and [[edges]])")


def _seed(name: str):
    """What SCENARIO names, validated (exit 2): a function adding its nodes and edges to a graph.

    A TOML file whose top-level keys are all among ``schema``, ``nodes`` and ``edges`` is
    a kg graph file, read by :func:`kg.load_graph`; anything else (a bundled scene's name
    included) is a scenario, read and validated whole by
    :func:`attention.trials.scenario_file.load_scenario` as ``neck simulate`` reads it.
    """
    import kg
    from attention.trials.scenario_file import ScenarioError, load_scenario, scenario_path
    from kg.files import read_toml

    path = scenario_path(name)
    try:
        data = read_toml(path)
    except (OSError, kg.GraphError):
        data = None  # load_scenario says what is wrong with the file
    if isinstance(data, dict) and set(data) <= _GRAPH_FILE_KEYS:
        try:
            entries = kg.load_graph(path).to_dict()
        except kg.GraphError as exc:
            raise _Usage(f"bad graph file (read as a kg graph file: it has no scenario keys): "
                         f"{exc}; {_KINDS}") from exc
        return lambda graph: kg.graph_from_dict(entries, graph)
    try:
        scenario = load_scenario(path)
    except ScenarioError as exc:
        raise _Usage(f"bad scenario: {exc}; {_KINDS}") from exc
    return scenario.build_graph


class _Usage(Exception):
    pass


# The replica's options as this command's flags (dump has no --listen or --allow-remote;
# dump's own --connect is the only endpoint it is given).
_FLAGS = {"name": "--name", "listen": "--listen", "connect": "--connect",
          "zenoh_config": "--zenoh-config", "allow_remote": "--allow-remote"}


def _open(args, **kwargs):
    from kg import GraphError
    from kg.replicated import ReplicatedGraph
    from neck_cli.common import kg_option_error

    try:
        return ReplicatedGraph(args.name, zenoh_config=args.zenoh_config, **kwargs)
    except GraphError as exc:
        raise _Usage(kg_option_error(exc, _FLAGS, "--name")) from exc


def run_serve(args) -> int:
    from neck_cli.ros2_opts import check_ros2

    try:
        problem = check_ros2(args)
        if problem:
            raise _Usage(problem)
        seed = _seed(args.scenario) if args.scenario else None
        if args.listen is not None and not [e for e in args.listen if e]:
            raise _Usage("--listen needs an endpoint (serve must listen somewhere)")
        graph = _open(args, listen=args.listen, connect=args.connect, scouting=args.scouting,
                      allow_remote=args.allow_remote)
    except _Usage as exc:
        args._parser.error(str(exc))
    except (ImportError, ConnectionError) as exc:
        print(f"neck kg serve: {exc}", file=sys.stderr)
        return EXIT_FAIL
    if graph.endpoint is None:  # every listen failed (exit_on_failure off in a config)
        graph.close()  # before seeding: a seed published now would stay in the peers' graph
        print("neck kg serve: the replica listens nowhere: no listen endpoint could be "
              "bound (in use by another process?); give a free one with --listen",
              file=sys.stderr)
        return EXIT_FAIL
    stop = threading.Event()
    ros = None
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        if seed is not None:
            import kg

            try:
                with graph.transaction():  # all of it, in one message, or nothing
                    seed(graph)
            except kg.GraphError as exc:
                print(f"neck kg serve: {args.scenario} conflicts with the shared graph: {exc}",
                      file=sys.stderr)
                return EXIT_FAIL
        print(graph.endpoint, flush=True)
        print(f"serving graph {args.name!r} (replica {graph.replica_id}, {len(graph.nodes())} nodes, "
              f"{len(graph.edges())} edges) on {', '.join(graph.endpoints)}; Ctrl-C or SIGTERM stops",
              file=sys.stderr, flush=True)
        if args.ros2:
            from neck_cli.ros2_opts import describe, open_ros2

            ros = open_ros2(args)
            ros.bridge_graph(graph)
            print(f"neck kg serve: {describe(ros)}", file=sys.stderr, flush=True)
        from kg.replicated import ReplicaFailed

        while not stop.wait(1.0):
            try:
                graph.check_health()  # a replica that stopped merging would serve stale state
            except ReplicaFailed as exc:
                print(f"neck kg serve: {exc}", file=sys.stderr)
                return EXIT_FAIL
            if ros is not None and ros.graph.error is not None:
                return EXIT_FAIL      # close_ros2 below says why
    finally:
        if ros is not None:
            from neck_cli.ros2_opts import close_ros2

            close_ros2(ros, "kg serve")
        graph.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return EXIT_OK


def run_dump(args) -> int:
    try:
        graph = _open(args, listen=[], connect=[args.connect], join_timeout=args.timeout)
    except _Usage as exc:
        args._parser.error(str(exc))
    except (ImportError, ConnectionError) as exc:
        print(f"neck kg dump: {exc}", file=sys.stderr)
        return EXIT_FAIL
    try:
        if not graph.peers():
            print(f"neck kg dump: no replica of graph {args.name!r} answered at {args.connect} "
                  f"within {args.timeout} s", file=sys.stderr)
            return EXIT_FAIL
        if graph.stats["rejected"]:  # what was printed would not be what the peers hold
            print(f"neck kg dump: the peers of graph {args.name!r} at {args.connect} sent "
                  f"{graph.stats['rejected']} malformed message(s), dropped; no dump",
                  file=sys.stderr)
            return EXIT_FAIL
        data = graph.to_dict()
    finally:
        graph.close()
    if args.json:
        print(json.dumps(data))
    else:
        print(format_graph(args.name, args.connect, data))
    return EXIT_OK


def _numbers(values) -> str:
    return "(" + ", ".join(f"{v:g}" for v in values) + ")"


def format_graph(name: str, where: str, data: dict) -> str:
    """The readable dump: nodes by type, then text edges, then transforms."""
    nodes, edges = data["nodes"], data["edges"]
    lines = [f"graph {name!r} at {where}: {len(nodes)} nodes, {len(edges)} edges"]
    by_type: dict[str, list[str]] = {}
    for n in nodes:
        by_type.setdefault(n["type"], []).append(n["id"])
    if nodes:
        lines.append("nodes:")
        lines += [f"  {t}: {', '.join(sorted(ids))}" for t, ids in sorted(by_type.items())]
    text = sorted((e for e in edges if "content" in e), key=lambda e: (e["source"], e["target"], e["content"]))
    if text:
        lines.append("text edges:")
        lines += [f"  {e['source']} -> {e['target']}: {e['content']}" for e in text]
    tfs = sorted((e for e in edges if "content" not in e), key=lambda e: (e["source"], e["target"]))
    if tfs:
        lines.append("transforms (pose of target in source):")
        for e in tfs:
            rot = f"rpy={_numbers(e['rpy'])}" if "rpy" in e else f"quat={_numbers(e['quat'])}"
            lines.append(f"  {e['source']} -> {e['target']}: xyz={_numbers(e['xyz'])} {rot}")
    return "\n".join(lines)
