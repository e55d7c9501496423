"""The ROS machine's side, in another process, with no ROS: a Zenoh router standing in for
rmw_zenoh's, and a plain Zenoh observer that reports what it sees.

    python ros_side.py router PORT          listen on tcp/127.0.0.1:PORT until stdin closes
    python ros_side.py observe PORT         report tokens and samples as JSON lines
    python ros_side.py observe_history PORT samples of transient-local topics, cache included

The observer is a Zenoh peer connected to the router, as an rmw_zenoh session is. It
prints ``{"ready": true}`` once subscribed, then one line per liveliness token
(``{"token": KEY, "alive": BOOL}``) and per sample on any ``<domain>/...`` key
(``{"key": KEY, "payload": HEX, "attachment": HEX | null}``) until stdin closes. Every
address is loopback.
"""

from __future__ import annotations

import json
import sys
import threading
from typing import Any

import zenoh


def _config(mode: str, port: int) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    ep = f"tcp/127.0.0.1:{port}"
    conf.insert_json5("listen/endpoints", json.dumps([ep] if mode == "router" else []))
    conf.insert_json5("connect/endpoints", json.dumps([] if mode == "router" else [ep]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/shared_memory/enabled", "false")
    return conf


def _say(lock: threading.Lock, **fields: object) -> None:
    with lock:
        sys.stdout.write(json.dumps(fields) + "\n")
        sys.stdout.flush()


def main(argv: list[str]) -> None:
    what, port = argv[0], int(argv[1])
    lock = threading.Lock()
    session = zenoh.open(_config("router" if what == "router" else "peer", port))
    keep: list[Any] = []
    if what == "observe":
        def on_token(sample: zenoh.Sample) -> None:
            _say(lock, token=str(sample.key_expr), alive=sample.kind == zenoh.SampleKind.PUT)

        def on_sample(sample: zenoh.Sample) -> None:
            att = sample.attachment
            _say(lock, key=str(sample.key_expr), payload=sample.payload.to_bytes().hex(),
                 attachment=None if att is None else att.to_bytes().hex())

        keep.append(session.liveliness().declare_subscriber("@ros2_lv/**", on_token,
                                                            history=True))
        for domain in range(0, 10):
            keep.append(session.declare_subscriber(f"{domain}/**", on_sample))
    elif what == "observe_history":
        # As rmw_zenoh subscribes a transient-local topic: an advanced subscriber that
        # detects late publishers and queries their cache.
        import zenoh.ext as ze

        def on_cached(sample: zenoh.Sample) -> None:
            att = sample.attachment
            _say(lock, key=str(sample.key_expr), payload=sample.payload.to_bytes().hex(),
                 attachment=None if att is None else att.to_bytes().hex())

        keep.append(ze.declare_advanced_subscriber(
            session, "*/tf_static/*/*", on_cached, subscriber_detection=True,
            history=ze.HistoryConfig(detect_late_publishers=True, max_samples=10)))
    _say(lock, ready=True, zid=str(session.zid()))
    sys.stdin.read()
    for k in keep:
        k.undeclare()
    session.close()


if __name__ == "__main__":
    main(sys.argv[1:])
