"""``neck replay`` and ``neck view``: a recording's summary, figures and 3D view, from the file.

    neck replay FILE [--json] [--plot DIR]
    neck view FILE [--mode {auto,spawn,web}]

FILE is a ``.mcap`` file or a bag directory that ``--record`` wrote. ``neck replay`` prints
the run's summary computed again from the recorded samples and events (with ``--json`` the
``neck simulate --json`` object, equal to the run's own) and ``--plot DIR`` draws the
figures ``neck simulate --plot`` draws; a recording of ``neck monitor`` replays as the
joints' summary. A file cut short replays up to its last whole chunk, with a note on
stderr. ``neck view`` draws the recording in rerun (needs the ``viz`` extra): a native viewer
with a display, else the web viewer on 127.0.0.1, served until Ctrl-C. A file that is not
a recording, or a missing optional extra, exits 2.
"""

from __future__ import annotations

import argparse
import json
import sys

from neck_cli.capture import missing_extra, serve_until_interrupted, spawn_problem
from neck_cli.exits import EXIT_FAIL, EXIT_OK, EXIT_USAGE


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay", help="a recording's summary (and figures), from the file alone",
        description="Compute a recorded run's summary again from its samples and events; "
                    "with --json the `neck simulate --json` object.")
    p.add_argument("file", metavar="FILE", type=recording_arg,
                   help="a .mcap file or bag directory of --record")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="DIR", help="draw the run's figures into DIR")
    p.set_defaults(func=cmd_replay, _parser=p)

    p = subparsers.add_parser(
        "view", help="draw a recording in rerun (3D scene, head, timelines)",
        description="Show a recording in rerun: the scene, the points coloured by "
                    "unattended time, the head and its camera, and timelines.")
    p.add_argument("file", metavar="FILE", type=recording_arg,
                   help="a .mcap file or bag directory of --record")
    p.add_argument("--mode", choices=("auto", "spawn", "web"), default="auto",
                   help="spawn a native viewer, or serve the web viewer on 127.0.0.1 "
                        "(default auto: native with a display, else web)")
    p.set_defaults(func=cmd_view, _parser=p)


def recording_arg(text: str) -> str:
    """argparse type of FILE: never blank (an empty path would name the current directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("the recording is empty: give a .mcap file or a bag "
                                         "directory that --record wrote")
    return text


def _err(command: str, text: str) -> None:
    print(f"neck {command}: {text}", file=sys.stderr, flush=True)


def _load(command: str, path: str):
    """The recording, or an exit code (2) after saying why not."""
    for module in ("rosbags", "mcap"):
        problem = missing_extra(module, "record")
        if problem:
            _err(command, problem)
            return EXIT_USAGE
    from recording.reader import RecordingFileError, read_recording

    try:
        return read_recording(path)
    except RecordingFileError as exc:
        _err(command, str(exc))
        return EXIT_USAGE


def cmd_replay(args: argparse.Namespace) -> int:
    from recording.replay import ReplayError, replay

    if args.plot is not None:
        from neck_cli.attention_cmds import check_plot_dir

        problem = check_plot_dir(args.plot)
        if problem:
            _err("replay", f"--plot: {problem}")
            return EXIT_USAGE
    rec = _load("replay", args.file)
    if isinstance(rec, int):
        return rec
    try:
        result = replay(rec, record_timeline=args.plot is not None)
    except ReplayError as exc:
        _err("replay", str(exc))
        return EXIT_USAGE
    if args.plot is not None and result.report is None:
        _err("replay", "--plot: a recording without attention points (neck monitor's) has "
                       "no figures")
        return EXIT_USAGE
    for note in result.notes:
        _err("replay", note)
    s = result.summary
    if args.json:
        print(json.dumps(s), flush=True)
    elif result.report is not None:
        print(_format_attention(s, rec.start.data), flush=True)
    else:
        print(format_joints(s), flush=True)
    if args.plot is not None:
        _plot(rec, result, args.plot)
    return EXIT_OK


def _plot(rec, result, out: str) -> None:
    from attention.trials.experiments import results_for, run_entry
    from attention.trials.figures import write_figures

    start = rec.start.data
    end = rec.end.data if rec.end is not None else {}
    scene = start["scenario"]
    run = run_entry(scene, start["policy"], result.summary, result.report, result.t0,
                    end.get("plan"), result.summary["wall_s"])
    picture = start.get("picture") or {"static": True, "ids": [], "xyz": [], "pan": [],
                                       "tilt": [], "frames": [], "phases": []}
    results = results_for({(scene, start["policy"]): run}, {scene: picture},
                          dwell=start["dwell_s"], seed=start["seed"])
    for path in write_figures(results, out):
        _err("replay", f"wrote {path}")


def _format_attention(s: dict, start: dict) -> str:
    """``neck simulate``'s text; a recording of ``neck run``, or of a run that did not end
    (no wall time), says what recorded it instead of 'simulated in'."""
    from neck_cli.attention_cmds import format_summary

    lines = format_summary(s).splitlines()
    wall = s.get("wall_s")
    if start.get("command") != "simulate" or not isinstance(wall, float) or wall != wall:
        lines[0] = (f"scenario {s['scenario']}  policy {s['policy']}  {s['duration_s']:.1f} s "
                    f"recorded by neck {start.get('command')} ({start.get('clock')} clock)")
    return "\n".join(lines)


def format_joints(s: dict) -> str:
    lines = [f"{s['command'] or 'recording'}: {s['samples']} readings over "
             f"{s['duration_s']:.1f} s"]
    for name, j in s["joints"].items():
        warn = f"  {j['outside_limits']} readings OUTSIDE its limits" if j["outside_limits"] \
            else ""
        alerts = f"  alerts: {', '.join(j['alerts'])}" if j["alerts"] else ""
        lines.append(f"  {name:<5} {j['min_rad']:+.3f} .. {j['max_rad']:+.3f} rad  peak "
                     f"{j['max_speed_rad_s']:.2f} rad/s{warn}{alerts}")
    return "\n".join(lines)


def cmd_view(args: argparse.Namespace) -> int:
    problem = missing_extra("rerun", "viz") or spawn_problem(args.mode)
    if problem:
        _err("view", problem)
        return EXIT_USAGE
    rec = _load("view", args.file)
    if isinstance(rec, int):
        return rec
    if rec.start is None or "head" not in rec.start.data:
        _err("view", f"{args.file} has no /neck/run_info START with the head: not a neck "
                     "recording, or cut before its first chunk")
        return EXIT_USAGE
    from neck_driver.config import HeadConfig
    from recording.attention_feed import head_geometry
    from recording.rerun_view import RerunView, open_stream

    for note in ([f"the file ends early (after byte {rec.info.truncated_at})"]
                 if rec.info.truncated else []):
        _err("view", note)
    geometry = head_geometry(HeadConfig.from_dict(rec.start.data["head"]))
    sink = open_stream(args.mode, application="neck view")
    view = RerunView(sink.stream, geometry,
                     stamp_offset_s=float(rec.start.data.get("stamp_offset_s", 0.0)))
    for record in rec.records:
        view.log(record)
    try:
        sink.close()
    except Exception as exc:      # rerun's RuntimeError: the viewer never came or went away
        _err("view", f"the viewer did not take the recording: {exc}")
        return EXIT_FAIL
    _err("view", f"{len(rec.records)} records drawn")
    if sink.address:
        serve_until_interrupted("view", sink.address)
    return EXIT_OK
