"""``neck run``: run an attention scenario in real time on a head.

    neck run SCENARIO --port URL [--config FILE] [--policy NAME] [--duration S] [--json]
             [--record PATH] [--view [MODE]]
             [--ros2 [--ros2-connect EP]... [--ros2-name NAME] [--ros2-namespace NS] ...]
             [--kg-name NAME [--kg-listen EP]... [--kg-connect EP]... [--kg-scouting]
                             [--kg-allow-remote] [--kg-config FILE]]

Ctrl-C, SIGTERM or SIGHUP stop it at its next tick and bring the head to rest, then it
exits 128 + the signal; bad input is exit 2 before anything moves (``docs/design.md``,
Command line: neck run). ``--record`` and ``--view`` record the run and show it live
(:mod:`neck_cli.capture`); they never slow the loop, and a recording is closed on every path.
``--ros2`` makes the head a ROS 2 node on rmw_zenoh (:mod:`neck_cli.ros2_opts`): its topics
off the loop's thread, the graph shared on ``graph_update``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import threading

from neck_cli.common import scenario_arg
from neck_cli.exits import EXIT_FAIL, EXIT_OK, EXIT_USAGE, guard
from neck_cli.signals import calling, signal_name

REFRESH_S = 0.2          # the live status line


def register(subparsers: argparse._SubParsersAction) -> None:
    from attention.policies import policy_names
    from neck_cli.common import add_port_option

    p = subparsers.add_parser(
        "run", help="run an attention scenario in real time on a head",
        description="Run a scenario (TOML) in real time on a head - a U2D2, the path "
                    "`neck emulate` prints, or fake://demo: its events fire at their "
                    "wall-clock times and the attention system drives the neck. Ctrl-C "
                    "stops it; the head goes to rest and the summary is printed.")
    p.add_argument("scenario", metavar="SCENARIO", type=scenario_arg,
                   help="scenario file, or a bundled scene (as for `neck simulate`)")
    add_port_option(p)
    p.add_argument("--config", metavar="FILE",
                   help="head configuration file (default: the scenario's [head], else the "
                        "built-in demo head)")
    p.add_argument("--policy", choices=policy_names(), default="paper",
                   help="selection policy (default: paper)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="seconds to run (default: the scenario's duration)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    from neck_cli.capture import add_capture_options

    add_capture_options(p, view=True)
    from neck_cli.ros2_opts import add_ros2_options

    add_ros2_options(p)
    kg = p.add_argument_group(
        "shared graph (Zenoh)",
        "run on a replicated graph that planners in other processes write "
        "(needs the zenoh extra: pip install -e '.[zenoh]' from the checkout)")
    kg.add_argument("--kg-name", metavar="NAME",
                    help="join the replicated graph NAME (its Zenoh key prefix) instead of "
                         "using an in-process graph; the scenario seeds it only if it is empty")
    kg.add_argument("--kg-listen", action="append", metavar="EP",
                    help="Zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447 "
                         "(default: loopback only)")
    kg.add_argument("--kg-connect", action="append", metavar="EP",
                    help="Zenoh endpoint of a peer to connect to (repeatable)")
    kg.add_argument("--kg-scouting", action="store_true", help="enable Zenoh multicast scouting")
    kg.add_argument("--kg-allow-remote", action="store_true",
                    help="permit a non-loopback --kg-listen endpoint (restrict writers first)")
    kg.add_argument("--kg-config", metavar="FILE",
                    help="Zenoh JSON5 config applied first (authentication, TLS, access control)")
    p.set_defaults(func=cmd_run, _parser=p)


def _err(message: str) -> None:
    print(f"neck run: {message}", file=sys.stderr, flush=True)


def format_run(s: dict, port: str) -> str:
    from neck_cli.attention_cmds import format_summary

    head = (f"scenario {s['scenario']}  policy {s['policy']}  {s['duration_s']:.1f} s on "
            f"{port} ({s['clock']} clock)  stopped: {s['stopped']}")
    lines = [head, *format_summary(s).splitlines()[1:]]
    f = s["faults"]
    lines.append(f"  communication               {f.get('retries', 0)} retries, "
                 f"{f.get('timeouts', 0)} timeouts, {f.get('corrupt', 0)} corrupt, "
                 f"{f['failed_cycles']} failed transactions, {f['outages']} outages "
                 f"(longest {f['longest_outage_s']:.2f} s)")
    for a in s["alerts"]:
        what = "recovered" if a["action"] == "recover" else "stopped"
        lines.append(f"  alert at {a['time']:7.2f} s          {a['joint']} (ID {a['servo_id']}): "
                     f"{', '.join(a['names']) or a['flags']} -> {what}")
    for c in s["client_errors"]:
        lines.append(f"  client disabled             {c['client']}: {c['error']}")
    if s.get("kg"):
        k = s["kg"]
        lines.append(f"  shared graph                {k['name']} at {k['endpoint'] or '-'} "
                     f"(replica {k['replica']}, {'seeded' if k['seeded'] else 'joined'}, "
                     f"{len(k['peers'])} peer{'' if len(k['peers']) == 1 else 's'} at the end)")
    if s["error"]:
        lines.append(f"  error                       {s['error']['message']}")
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    from attention.trials.scenario_file import ScenarioError, load_scenario, scenario_path
    from neck_cli.common import connect_neck
    from neck_driver.errors import ConfigError

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        _err(f"--duration must be a positive number of seconds, got {args.duration}")
        return EXIT_USAGE
    if not args.port:
        _err("--port URL is required (or set NECK_PORT)")
        return EXIT_USAGE
    from neck_cli.capture import check_capture
    from neck_cli.ros2_opts import check_ros2

    problem = check_capture(args) or check_ros2(args)
    if problem:
        _err(problem)
        return EXIT_USAGE
    flags = [f for f, v in (("--kg-listen", args.kg_listen), ("--kg-connect", args.kg_connect),
                            ("--kg-scouting", args.kg_scouting),
                            ("--kg-allow-remote", args.kg_allow_remote),
                            ("--kg-config", args.kg_config)) if v]
    if flags and args.kg_name is None:
        _err(f"{', '.join(flags)} need{'s' if len(flags) == 1 else ''} --kg-name NAME "
             "(the replicated graph to join)")
        return EXIT_USAGE
    try:
        scenario = load_scenario(scenario_path(args.scenario))
    except ScenarioError as exc:
        _err(f"bad scenario: {exc}")
        return EXIT_USAGE
    try:
        if args.config:
            from neck_driver.config import load_config

            cfg = load_config(args.config)
        else:
            cfg = scenario.head_config()
    except ConfigError as exc:
        _err(f"bad head file: {exc}")
        return EXIT_USAGE
    duration = scenario.duration if args.duration is None else args.duration
    try:
        shared = _open_shared(args)
    except _Exit as exc:
        return exc.code
    connected = []

    def body() -> int:
        neck = connect_neck(args.port, cfg)
        connected.append(neck)
        try:
            graph, kg_info = _graph(args, scenario, shared)
            return _run(args, scenario, cfg, neck, duration, graph, kg_info)
        finally:
            neck.close()

    def report(exc: BaseException, code: int) -> None:
        if code == EXIT_USAGE or connected:
            _err(str(exc))
        else:
            _err(f"cannot connect to the head on {args.port}: {exc}")

    try:
        return guard(body, report)
    finally:
        if shared is not None:
            shared.close()


_KG_FLAGS = {"name": "--kg-name", "listen": "--kg-listen", "connect": "--kg-connect",
             "zenoh_config": "--kg-config", "allow_remote": "--kg-allow-remote"}


class _Exit(Exception):
    def __init__(self, code: int):
        self.code = code


def _open_shared(args):
    """The replica ``--kg-*`` asks for (joined to its peers), or None; _Exit on failure."""
    if args.kg_name is None:
        return None
    from kg import GraphError
    from kg.replicated import from_options

    try:
        return from_options(args.kg_name, listen=args.kg_listen, connect=args.kg_connect,
                            scouting=args.kg_scouting, allow_remote=args.kg_allow_remote,
                            zenoh_config=args.kg_config)
    except GraphError as exc:
        from neck_cli.common import kg_option_error

        _err(kg_option_error(exc, _KG_FLAGS, "--kg-name"))
        raise _Exit(EXIT_USAGE) from None
    except ImportError as exc:
        _err(f"--kg-name: {exc}")
        raise _Exit(EXIT_USAGE) from None
    except ConnectionError as exc:
        _err(f"the shared graph {args.kg_name!r} could not start: {exc}")
        raise _Exit(EXIT_FAIL) from None


def _graph(args, scenario, shared):
    """The graph to run on and the summary's ``kg`` entry (None for an in-process graph)."""
    if shared is None:
        return scenario.build_graph(), None
    with shared.transaction():  # no peer's change lands between the look and the seeding
        seeded = not shared.nodes()
        if seeded:
            scenario.build_graph(shared)
    nodes, edges = len(shared.nodes()), len(shared.edges())
    _err(f"graph {shared.name} at {shared.endpoint or '(not listening)'} (replica "
         f"{shared.replica_id}; {nodes} nodes, {edges} edges; "
         f"{'seeded from the scenario' if seeded else 'as the peers hold it'})")
    return shared, {"name": shared.name, "endpoint": shared.endpoint,
                    "endpoints": list(shared.endpoints), "replica": shared.replica_id,
                    "seeded": seeded}


def _run(args, scenario, cfg, neck, duration: float, graph, kg_info) -> int:
    from neck_cli.capture import serve_until_interrupted
    from neck_cli.run_console import Console, LogHandler

    console = Console(sys.stderr)
    handler = LogHandler(console)
    loggers = [logging.getLogger(name) for name in ("attention", "kg", "neck_ros2")]
    for lg in loggers:
        lg.addHandler(handler)
        if lg.getEffectiveLevel() > logging.WARNING:
            lg.setLevel(logging.WARNING)
    stop = threading.Event()
    caught: list[int] = []

    def on_signal(signum: int) -> None:
        caught.append(signum)
        stop.set()

    with calling(on_signal):
        capture = _capture(args, scenario, cfg, neck, duration)
        try:
            code = _attend(args, scenario, cfg, neck, duration, graph, kg_info, console,
                           stop, caught, capture)
        except BaseException:
            if capture is not None:     # what it wrote stays readable
                capture.finish(neck.clock.now(), None, wait_view=False)
            raise
        finally:
            for lg in loggers:
                lg.removeHandler(handler)
    # Outside the callback: here Ctrl-C ends the web view's serving (a stopped run does not).
    if capture is not None and capture.view is not None and capture.view.address \
            and not caught:
        serve_until_interrupted("run", capture.view.address)
    return code


def _attend(args, scenario, cfg, neck, duration, graph, kg_info, console, stop,
            caught: list[int], capture) -> int:
    from attention.kinematics import HeadModel
    from attention.policies import make_policy

    policy = make_policy(args.policy)    # an object: END keeps a planning policy's plan
    listeners, hooks = [], []
    if capture is not None:
        listeners.append(capture.attention_feed(HeadModel.from_config(cfg)))
        hooks.append(capture.scene_watch(graph, scenario.robot))
    ros = None
    if args.ros2:
        from neck_cli.ros2_opts import run_on_ros2

        ros = run_on_ros2(args, cfg, neck.clock, graph, scenario.robot, listeners, hooks,
                          start=_start(args, scenario, duration))
    try:
        return _attend_on(args, scenario, cfg, neck, duration, graph, kg_info, console, stop,
                          caught, capture, policy, listeners, hooks, ros)
    finally:
        if ros is not None and not ros.closed:    # _attend_on closes it on its way out
            from neck_cli.ros2_opts import close_ros2

            close_ros2(ros, "run")


def _attend_on(args, scenario, cfg, neck, duration, graph, kg_info, console, stop,
               caught: list[int], capture, policy, listeners, hooks, ros) -> int:
    from attention.system import AttentionSystem
    from neck_cli.attention_cmds import end_data, summary_reporters
    from neck_cli.run_console import status_text

    # The scenario's own content defines the bound, on a shared graph too.
    system = AttentionSystem(graph, neck, cfg, policy, neck.clock, scenario=scenario,
                             reporters=summary_reporters(), listeners=listeners, hooks=hooks)
    try:
        system.start(duration)
    except Exception as exc:
        console.end()
        _err(f"the run could not start: {exc}")
        if capture is not None:
            capture.finish(neck.clock.now(), None, wait_view=False)
        return EXIT_FAIL
    while not stop.is_set() and not system.wait(REFRESH_S):
        st = system.status()
        console.status("neck run: " + status_text(st, duration), st.time_s)
    console.end()
    reason = signal_name(caught[0]) if caught else "stop"
    if caught:
        console.message(f"neck run: {reason}: stopping, bringing the head to rest")
    summary = system.stop(reason=reason)
    assert summary is not None  # the run started above
    if kg_info is not None:
        summary = {**summary, "kg": {**kg_info, "peers": graph.peers()}}
    ros_ok = True
    if ros is not None:      # closed before the summary: what was queued went out
        from neck_cli.ros2_opts import close_ros2

        t0, t_end = system.times
        stats, ros_ok = close_ros2(ros, "run", t_end if t_end is not None else neck.clock.now(),
                                   end_data(t0, t_end, summary, policy))
        summary = {**summary, "ros2": stats}
    if args.json:
        print(json.dumps(summary), flush=True)
    else:
        print(format_run(summary, args.port), flush=True)
    code = EXIT_OK
    if capture is not None:
        t0, t_end = system.times
        code = capture.finish(t_end if t_end is not None else neck.clock.now(),
                              end_data(t0, t_end, summary, policy), wait_view=False)
    # The error itself went to stderr as it happened (the log) and is in the summary.
    if system.error is not None or not ros_ok:
        return EXIT_FAIL
    if caught:
        _err(f"interrupted by {reason}: the head was brought to rest")
        return 128 + caught[0]
    return code


def _capture(args, scenario, cfg, neck, duration: float):
    """The recorder and live view of the run (a :class:`neck_cli.capture.Capture`), or None
    when neither is asked for."""
    if not (args.record or args.view):
        return None
    from neck_cli.capture import Capture

    capture = Capture(args, "run", cfg, simulated=bool(getattr(neck.clock, "simulated", False)),
                      now=neck.clock.now(), start=_start(args, scenario, duration))
    return capture


def _start(args, scenario, duration: float) -> dict:
    """What the run's START description says of it (the recording's and ROS 2's)."""
    from attention.trials.experiments import scene_picture
    from neck_cli.attention_cmds import start_data

    return start_data(scenario, args.policy, 0, 1.0, 0.025, 0.05, duration,
                      picture=scene_picture(scenario))
