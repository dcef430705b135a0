"""Access control: TLS against one CA, user/password logins and the router's ACL, on loopback.

One router with throwaway credentials serves the module (real Zenoh sessions in the test
process); every wait is bounded: a refused session gives up after REFUSE_MS, a message that
must not arrive is checked once a message sent after it (on the same link) has arrived.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time

import pytest
import zenoh

from ir2swarm import wire
from ir2swarm.config import ConfigError
from ir2swarm.runtime import security as sec
from ir2swarm.runtime.session import client_session, free_loopback_endpoint, open_router, session_config

RUN = "sec"
NAMES = ["world", "broker", "robot-0", "robot-1", "robot-2"]
REFUSE_MS = 1500  # a refused client's zenoh.open gives up after this
WAIT_S = 5.0
keys = wire.Keys(RUN)


@pytest.fixture(scope="module")
def net(tmp_path_factory):
    d = tmp_path_factory.mktemp("secure")
    router_creds, clients = sec.make_loopback_credentials(d / "creds", NAMES)
    endpoint = sec.tls_endpoint(free_loopback_endpoint())
    router = open_router(endpoint, sec.RouterSecurity(router_creds, sec.acl_rules(RUN, NAMES)))
    try:
        yield endpoint, clients, d
    finally:
        router.close()


def open_client(endpoint: str, creds: sec.Credentials | None) -> zenoh.Session:
    conf = session_config("client", connect=endpoint, security=creds)
    conf.insert_json5("connect/timeout_ms", json.dumps(REFUSE_MS))
    return zenoh.open(conf)


def refused(endpoint: str, creds: sec.Credentials | None) -> bool:
    t0 = time.monotonic()
    try:
        open_client(endpoint, creds).close()
    except zenoh.ZError:
        assert time.monotonic() - t0 < REFUSE_MS / 1000 + 3.0  # bounded: gives up, never hangs
        return True
    return False


def fifo():
    return zenoh.handlers.FifoChannel(256)


def received(sub) -> list[bytes]:
    out = []
    while (s := sub.try_recv()) is not None:
        out.append(s.payload.to_bytes())
    return out


def wait_for(sub, payload: bytes, got: list[bytes]) -> list[bytes]:
    """Everything `sub` receives until `payload` arrives (bounded by WAIT_S)."""
    deadline = time.monotonic() + WAIT_S
    while payload not in got:
        assert time.monotonic() < deadline, f"{payload!r} never arrived (got {got})"
        got += received(sub)
        time.sleep(0.01)
    return got


def settle() -> None:
    time.sleep(0.3)  # declarations reach the router and come back as interest (no event to wait on)


# -- credentials -------------------------------------------------------------------------------

def test_credential_files_are_private_and_load(net):
    _, clients, d = net
    root = d / "creds"
    for path in [root, *root.iterdir()]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o700, path
    for name in NAMES:
        c = sec.load_credentials(root / name)
        assert c == clients[name] and c.user == name
        for secret in (c.key, c.password_file):
            assert stat.S_IMODE(secret.stat().st_mode) == 0o600, secret
    users = dict(line.split(":") for line in (root / "router" / "users.txt").read_text().split())
    assert users == {n: clients[n].password() for n in NAMES}
    assert len(set(users.values())) == len(NAMES)
    # the CA's private key is never written: nothing can be signed for this CA afterwards
    keys_on_disk = [p for p in root.rglob("*") if p.is_file() and b"PRIVATE KEY" in p.read_bytes()]
    assert sorted(p.parent.name for p in keys_on_disk) == sorted(NAMES + ["router"])


def test_yaml_security_section(net, tmp_path):
    _, clients, d = net
    c = clients["robot-0"]
    yml = tmp_path / "robot0.yaml"
    yml.write_text(f"security:\n  ca: {c.ca}\n  cert: {c.cert}\n  key: {c.key}\n  user: robot-0\n"
                   f"  password_file: {c.password_file}\n")
    assert sec.load_credentials(yml) == c
    yml.write_text(f"security:\n  ca: {c.ca}\n  user: robot-0\n")
    with pytest.raises(ConfigError, match="security.cert"):
        sec.load_credentials(yml)
    yml.write_text(f"security:\n  ca: {c.ca}\n  cert: {c.cert}\n  key: {c.key}\n  user: robot-0\n  password: x\n")
    with pytest.raises(ConfigError, match="password"):
        sec.load_credentials(yml)
    with pytest.raises(ConfigError, match="no such file"):
        sec.load_credentials(tmp_path / "missing")
    with pytest.raises(ConfigError, match="identity"):
        sec.make_loopback_credentials(tmp_path / "x", ["robot-0", "robot 1"])
    with pytest.raises(ConfigError, match="tls/"):
        session_config("client", connect="tcp/127.0.0.1:7447", security=c)


def test_acl_is_default_deny_and_needs_user_and_certificate():
    acl = sec.acl_rules(RUN, ["broker", "robot-3"])
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {s["id"]: (s["usernames"], s["cert_common_names"]) for s in acl["subjects"]} == {
        "broker": (["broker"], ["broker"]), "robot-3": (["robot-3"], ["robot-3"])}
    assert all(r["permission"] == "allow" for r in acl["rules"])
    sends = {r["id"]: r["key_exprs"] for r in acl["rules"] if r["id"].endswith(":send")}
    assert sends["robot-3:send"] == [keys.decision(3), keys.tx(3), keys.team("*", 3), "robot3/goal"]
    assert sends["broker:send"] == [f"ir2/{RUN}/radio/rx/*"]


# -- refused sessions --------------------------------------------------------------------------

def test_client_without_credentials_is_refused(net):
    endpoint, clients, _ = net
    assert refused(endpoint.replace("tls/", "tcp/"), None)  # plain TCP to the TLS port
    ca_only = zenoh.Config()  # trusts the router, shows no certificate and no login
    for k, v in (("mode", "client"), ("connect/endpoints", [endpoint]), ("scouting/multicast/enabled", False),
                 ("transport/link/tls/root_ca_certificate", str(clients["robot-0"].ca)),
                 ("connect/timeout_ms", REFUSE_MS)):
        ca_only.insert_json5(k, json.dumps(v))
    with pytest.raises(zenoh.ZError):
        zenoh.open(ca_only).close()


def test_wrong_password_is_refused(net, tmp_path):
    endpoint, clients, _ = net
    c = clients["robot-1"]
    wrong = tmp_path / "password"
    wrong.write_text("not-the-password")
    assert not refused(endpoint, c)  # the control: right credentials get in
    assert refused(endpoint, sec.Credentials(c.ca, c.cert, c.key, c.user, wrong))


def test_wrong_ca_is_refused(net, tmp_path):
    endpoint, clients, _ = net
    _, other = sec.make_loopback_credentials(tmp_path / "other", ["robot-1"])
    mine, theirs = clients["robot-1"], other["robot-1"]
    # we do not trust the router's certificate / the router does not trust ours
    assert refused(endpoint, sec.Credentials(theirs.ca, mine.cert, mine.key, mine.user, mine.password_file))
    assert refused(endpoint, sec.Credentials(mine.ca, theirs.cert, theirs.key, mine.user, mine.password_file))


def test_refused_process_session_says_why(net, tmp_path, monkeypatch):
    endpoint, clients, _ = net
    c = clients["robot-1"]
    wrong = tmp_path / "password"
    wrong.write_text("nope")
    bad = sec.Credentials(c.ca, c.cert, c.key, c.user, wrong)
    monkeypatch.setattr(sec, "CONNECT_TIMEOUT_MS", REFUSE_MS)
    with pytest.raises(ConnectionError, match="refused our CA, certificate, user or password"):
        with client_session(endpoint, bad):
            pass


# -- the ACL on a logged-in robot ----------------------------------------------------------------

@pytest.fixture
def sessions(net):
    endpoint, clients, _ = net
    opened = {}
    try:
        for name in NAMES:
            opened[name] = open_client(endpoint, clients[name])
        yield opened
    finally:
        for s in opened.values():
            s.close()


def test_robot_cannot_read_another_robots_receive_key(sessions):
    s = sessions
    mine = s["robot-0"].declare_subscriber(keys.rx(0), fifo())
    snoops = [s["robot-1"].declare_subscriber(k, fifo()) for k in (keys.rx(0), f"ir2/{RUN}/radio/rx/*",
                                                                   f"ir2/{RUN}/**", keys.obs(0))]
    own = s["robot-1"].declare_subscriber(keys.rx(1), fifo())
    settle()
    pub = s["broker"].declare_publisher(keys.rx(0))
    pub.put(b"for robot 0")
    s["world"].declare_publisher(keys.obs(0)).put(b"obs 0")
    s["broker"].declare_publisher(keys.rx(1)).put(b"for robot 1")
    wait_for(mine, b"for robot 0", [])
    wait_for(own, b"for robot 1", [])  # sent last, on the same link as everything robot 1 could get
    leaked = [m for x in snoops for m in received(x) if m != b"for robot 1"]  # its own, fanned out locally
    assert leaked == []


def test_robot_cannot_publish_as_another_robot(sessions):
    s = sessions
    at_broker = s["broker"].declare_subscriber(keys.tx("*"), fifo())
    at_world = s["world"].declare_subscriber(keys.decision("*"), fifo())
    at_robot0 = [s["robot-0"].declare_subscriber(k, fifo()) for k in (keys.control, keys.obs(0), keys.rx(0))]
    settle()
    r1 = s["robot-1"]
    for key in (keys.tx(0), keys.decision(0), keys.control, keys.obs(0), keys.rx(0)):
        r1.declare_publisher(key).put(b"forged")
    r1.declare_publisher(keys.tx(1)).put(b"tx 1")
    r1.declare_publisher(keys.decision(1)).put(b"decision 1")
    assert wait_for(at_broker, b"tx 1", []) == [b"tx 1"]
    assert wait_for(at_world, b"decision 1", []) == [b"decision 1"]
    s["world"].declare_publisher(keys.control).put(b"stop")  # after the forgeries, on robot 0's link
    got = wait_for(at_robot0[0], b"stop", [])
    assert got == [b"stop"] and received(at_robot0[1]) == [] and received(at_robot0[2]) == []


def test_password_without_its_certificate_gets_nothing(net):
    """robot-1's certificate with robot-0's login: in, but no ACL subject matches it."""
    endpoint, clients, _ = net
    c0, c1 = clients["robot-0"], clients["robot-1"]
    mixed = sec.Credentials(c1.ca, c1.cert, c1.key, c0.user, c0.password_file)
    with open_client(endpoint, clients["broker"]) as broker, open_client(endpoint, mixed) as thief, \
            open_client(endpoint, c0) as honest:
        at_broker = broker.declare_subscriber(keys.tx("*"), fifo())
        snoop = thief.declare_subscriber(keys.rx(0), fifo())
        settle()
        thief.declare_publisher(keys.tx(0)).put(b"forged")
        broker.declare_publisher(keys.rx(0)).put(b"for robot 0")
        honest.declare_publisher(keys.tx(0)).put(b"tx 0")
        assert wait_for(at_broker, b"tx 0", []) == [b"tx 0"]
        time.sleep(0.2)
        assert received(snoop) == []


def test_resync_only_from_the_robot_itself(sessions):
    s = sessions
    forged = s["robot-1"].declare_queryable(keys.resync(0), fifo())
    honest = s["robot-1"].declare_queryable(keys.resync(1), fifo())
    settle()
    assert list(s["robot-2"].get(f"{keys.resync(0, 2)}?since=0", fifo(), timeout=1.0)) == []
    assert forged.try_recv() is None
    # robot 2 cannot ask in robot 0's name (the asker is the key's last part)
    assert list(s["robot-2"].get(f"{keys.resync(1, 0)}?since=0", fifo(), timeout=1.0)) == []
    assert honest.try_recv() is None
    replies = s["robot-2"].get(f"{keys.resync(1, 2)}?since=0", fifo(), timeout=WAIT_S)
    deadline = time.monotonic() + WAIT_S
    while (query := honest.try_recv()) is None:
        assert time.monotonic() < deadline, "robot 1 never got robot 2's query"
        time.sleep(0.01)
    assert wire.resync_asker(str(query.key_expr)) == 2
    query.reply_err(b"not connected")  # what a robot answers a teammate it has no radio link to
    query.drop()
    got = [r.err.payload.to_bytes() for r in replies]
    assert got == [b"not connected"]
    assert list(s["world"].get(keys.resync(1, 0), fifo(), timeout=1.0)) == []  # the world may not ask
    assert honest.try_recv() is None


def test_liveliness_only_own_token(sessions):
    s = sessions
    watch = s["world"].liveliness().declare_subscriber(keys.tokens, fifo(), history=True)
    # held in variables: a token object that is dropped is undeclared
    forged = [s["robot-1"].liveliness().declare_token(keys.token(role, 0)) for role in ("robot", "world")]
    own = s["robot-2"].liveliness().declare_token(keys.token("robot", 2))
    deadline = time.monotonic() + WAIT_S
    seen: list[tuple[str, bool]] = []  # (key, is a PUT)
    while not seen:
        assert time.monotonic() < deadline, "robot 2's own token never showed"
        while (x := watch.try_recv()) is not None:
            seen.append((str(x.key_expr), x.kind == zenoh.SampleKind.PUT))
        time.sleep(0.01)
    time.sleep(0.2)
    while (x := watch.try_recv()) is not None:
        seen.append((str(x.key_expr), x.kind == zenoh.SampleKind.PUT))
    assert set(seen) == {(keys.token("robot", 2), True)}  # (history and live may both say so)
    alive = {str(r.ok.key_expr) for r in s["broker"].liveliness().get(keys.tokens, timeout=1.0) if r.ok}
    assert alive == {keys.token("robot", 2)}
    for token in forged + [own]:
        token.undeclare()


# -- ir2swarm launch --secure ----------------------------------------------------------------------

def test_launch_secure_end_to_end(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ir2swarm.cli", "launch", "--secure", "--no-progress",
                             "--robots", "2", "--kind", "simple", "--max-steps", "20", "--out", str(run_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"launch --secure did not finish in 120 s:\n{out[-3000:]}")
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    assert proc.returncode == 0, out[-3000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["reason"] == "finished" and summary["steps"] == 20
    m = summary["messages"]
    assert m["sent"] > 0 and m["delivered"] > 0 and m["rejected"] == 0
    assert all(r["distance"] > 0 for r in summary["robots"])  # the robots' decisions reached the world
    secure = run_dir / "secure"
    assert sorted(p.name for p in secure.iterdir()) == ["broker", "robot-0", "robot-1", "router", "world"]
    assert stat.S_IMODE(secure.stat().st_mode) == 0o700
    passwords = [(secure / n / "password").read_text() for n in ("broker", "robot-0", "robot-1", "world")]
    logs = out + "".join(p.read_text() for p in run_dir.glob("*.log"))
    assert not any(pw in logs for pw in passwords)


def test_launch_secure_refuses_external_router(tmp_path, capsys):
    from ir2swarm.cli import main

    assert main(["launch", "--secure", "--connect", "tcp/127.0.0.1:7447", "--out", str(tmp_path / "r")]) == 2
    assert "--secure" in capsys.readouterr().err and not (tmp_path / "r").exists()
