"""Restricting who may write to the graph: Zenoh authentication plus access control.

The robot and the planner share one Zenoh configuration: authentication (``usrpwd``
against a credentials file, or TLS with client certificates from a test CA) and
``write_acl`` making the ``viewer`` read-only (by user name, or by certificate common
name). A peer authenticated as ``viewer`` sees the graph but cannot change it, not by
publishing and not through anti-entropy replies; a peer without credentials (or with
a certificate the CA did not sign) cannot connect at all. All in separate processes on
loopback.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time

import pytest
from kg_replicas import converge, endpoint, free_port

from kg.replicated import write_acl


def zenoh_json(user: str, password: str, creds=None, acl: bool = False) -> str:
    auth = {"user": user, "password": password}
    if creds is not None:
        auth["dictionary_file"] = str(creds)
    conf = {"transport/auth/usrpwd": auth}
    if acl:
        conf["access_control"] = write_acl("guarded", readers={"usernames": ["viewer"]})
    return json.dumps(conf)


def test_a_peer_the_acl_makes_read_only_cannot_change_the_graph(peers, tmp_path):
    creds = tmp_path / "credentials.txt"
    creds.write_text("robot:robot-pw\nplanner:planner-pw\nviewer:viewer-pw\n")
    port = free_port()
    common = ["--name", "guarded", "--sync-interval", "0.2"]
    robot = peers(*common, "--listen", endpoint(port),
                  "--zenoh-json", zenoh_json("robot", "robot-pw", creds, acl=True))
    planner = peers(*common, "--listen", endpoint(free_port()), "--connect", endpoint(port),
                    "--zenoh-json", zenoh_json("planner", "planner-pw", creds, acl=True))
    viewer = peers(*common, "--listen", endpoint(free_port()), "--connect", endpoint(port),
                   "--zenoh-json", zenoh_json("viewer", "viewer-pw"))
    stranger = peers(*common, "--listen", "", "--connect", endpoint(port), "--join-timeout", "0.5")

    assert planner.send(cmd="apply", ops=[["add_node", "robot", "robot"], ["add_node", "t1", "table"],
                                          ["add_edge", "robot", "t1", "want_see"]])["errors"] == [None] * 3
    dumps = converge([robot, planner, viewer])  # the viewer reads the graph
    trusted = dumps[0]["graph"]

    assert viewer.send(cmd="apply", ops=[["remove_edge", "robot", "t1", "want_see"],
                                         ["add_node", "intruder", "table"],
                                         ["add_edge", "robot", "intruder", "want_see"]])["errors"] == [None] * 3
    assert stranger.send(cmd="apply", ops=[["add_node", "stranger", "table"]])["errors"] == [None]
    time.sleep(1.5)  # several anti-entropy rounds
    for p in (robot, planner):
        assert p.send(cmd="sync")["synced"]
        assert p.dump()["graph"] == trusted
    assert stranger.dump()["peers"] == []  # no session: the robot never heard of it
    # The viewer still follows the trusted graph where it did not write.
    planner.send(cmd="apply", ops=[["add_node", "t2", "table"]])
    deadline = time.monotonic() + 5
    while not any(n["id"] == "t2" for n in viewer.dump()["graph"]["nodes"]):
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert robot.dump()["stats"]["rejected"] == 0


# -- the same with TLS: mutual authentication by certificates ------------------------------


def make_certs(directory) -> None:
    """A test CA, certificates it signs for robot / planner / viewer, and a rogue
    self-signed certificate that claims to be the planner (made with ``openssl``)."""
    run = lambda *args: subprocess.run(["openssl", *args], cwd=directory, check=True,  # noqa: E731
                                       capture_output=True)
    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
        "-days", "2", "-subj", "/CN=test-ca")
    for who in ("robot", "planner", "viewer"):
        run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{who}.key", "-out", f"{who}.csr",
            "-subj", f"/CN={who}")
        (directory / f"{who}.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n"
                                              "extendedKeyUsage=serverAuth,clientAuth\n")
        run("x509", "-req", "-in", f"{who}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
            "-out", f"{who}.pem", "-days", "2", "-extfile", f"{who}.ext")
    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "rogue.key", "-out", "rogue.pem",
        "-days", "2", "-subj", "/CN=planner", "-addext", "subjectAltName=DNS:localhost")


def tls_json(directory, who: str, acl: bool = False) -> str:
    d = str(directory)
    conf = {"transport/link/tls": {
        "root_ca_certificate": f"{d}/ca.pem", "enable_mtls": True,
        "listen_private_key": f"{d}/{who}.key", "listen_certificate": f"{d}/{who}.pem",
        "connect_private_key": f"{d}/{who}.key", "connect_certificate": f"{d}/{who}.pem"}}
    if acl:
        conf["access_control"] = write_acl("tls", readers={"cert_common_names": ["viewer"]})
    return json.dumps(conf)


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl to make test certificates")
def test_with_tls_only_certified_peers_connect_and_the_acl_holds_by_certificate_name(peers, tmp_path):
    make_certs(tmp_path)
    ep = f"tls/localhost:{free_port()}"
    common = ["--name", "tls", "--sync-interval", "0.2"]
    robot = peers(*common, "--listen", ep, "--zenoh-json", tls_json(tmp_path, "robot", acl=True))
    planner = peers(*common, "--listen", f"tls/localhost:{free_port()}", "--connect", ep,
                    "--zenoh-json", tls_json(tmp_path, "planner", acl=True))
    viewer = peers(*common, "--listen", "", "--connect", ep, "--zenoh-json", tls_json(tmp_path, "viewer"))
    rogue = peers(*common, "--listen", "", "--connect", ep, "--join-timeout", "0.5",
                  "--zenoh-json", tls_json(tmp_path, "rogue"))

    planner.send(cmd="apply", ops=[["add_node", "robot", "robot"], ["add_node", "t1", "table"],
                                   ["add_edge", "robot", "t1", "want_see"]])
    trusted = converge([robot, planner, viewer])[0]["graph"]
    viewer.send(cmd="apply", ops=[["add_node", "intruder", "table"]])
    rogue.send(cmd="apply", ops=[["add_node", "rogue", "table"]])
    time.sleep(1.0)
    for p in (robot, planner):
        assert p.send(cmd="sync")["synced"]
        assert p.dump()["graph"] == trusted
    assert rogue.dump()["peers"] == []  # its certificate is not from the CA: no session
