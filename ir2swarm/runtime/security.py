"""Access control for the Zenoh runtime: TLS, user/password authentication and a router ACL.

Every process is a client of one router (multicast scouting off, so peers never meet directly and
bypass the router's ACL). The router listens on TLS only and checks both sides' certificates
(mutual TLS against one CA); each process then authenticates with its own user name and password,
and the router's `access_control` (default deny) lets each identity put only on the keys it
transmits and subscribe only to the keys it receives (`acl_rules`). A process's identity is its
name: `world`, `broker`, `robot-<k>`, and for hardware teams `driver-<k>`; the user name and the
client certificate's common name are both that name, and an ACL subject needs both.

Credentials are files. `make_loopback_credentials(dir, names)` writes a throwaway CA (its private
key is never written, so nothing can be signed afterwards), a server certificate for 127.0.0.1 /
localhost, one client certificate, key and random password per name, laid out as

    DIR/router/   ca.pem cert.pem key.pem users.txt   (users.txt: `user:password` per line)
    DIR/<name>/   ca.pem cert.pem key.pem user password

(directories 0700, secrets 0600). A process is pointed at its own directory, or at a YAML file
with a `security:` section naming the same files (`load_credentials`), never given a password on
the command line. See docs/security.md for what this protects and what it does not.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import re
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from ir2swarm import wire
from ir2swarm.config import ConfigError, from_dict, read_yaml_mapping

ROUTER = "router"
_NAME = re.compile(r"^(world|broker|(robot|driver)-[0-9]{1,6})$")
_VALID_DAYS = 2  # throwaway certificates: long enough for a run, useless after


def check_name(name: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigError(f"security: identity {name!r}: use world, broker, robot-<k> or driver-<k>")
    return name


# -- credential files ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Credentials:
    """One client's files: the CA that signed the router, its own certificate and key, and its login."""

    ca: Path
    cert: Path
    key: Path
    user: str
    password_file: Path

    @property
    def user_dir(self) -> Path:
        """The directory holding these files (what --secure names, for a generated layout)."""
        return self.password_file.parent

    def password(self) -> str:
        text = self.password_file.read_text().strip()
        if not text or "\n" in text or ":" in text:
            raise ConfigError(f"security: {self.password_file}: one password on one line, without ':'")
        return text

    def check(self) -> "Credentials":
        check_name(self.user)
        for p in (self.ca, self.cert, self.key, self.password_file):
            if not p.is_file():
                raise ConfigError(f"security: no such file {p}")
        self.password()
        return self


@dataclass(frozen=True)
class RouterCredentials:
    ca: Path  # clients' certificates must chain to it (mutual TLS)
    cert: Path
    key: Path
    users_file: Path  # `user:password` per line


@dataclass
class SecuritySection:
    """The `security:` section of a process's YAML file (paths relative to that file)."""

    ca: str = ""
    cert: str = ""
    key: str = ""
    user: str = ""
    password_file: str = ""


def load_credentials(path: str | Path) -> Credentials:
    """A client's credentials: a directory laid out by `make_loopback_credentials`, or a YAML file
    with a `security:` section."""
    path = Path(path)
    if path.is_dir():
        user_file = path / "user"
        if not user_file.is_file():
            raise ConfigError(f"--secure: {path} has no 'user' file (not a credentials directory)")
        return Credentials(path / "ca.pem", path / "cert.pem", path / "key.pem", user_file.read_text().strip(),
                           path / "password").check()
    if not path.is_file():
        raise ConfigError(f"--secure: no such file or directory {path}")
    data = read_yaml_mapping(path)
    if set(data) != {"security"}:
        raise ConfigError(f"--secure: {path} must hold one 'security:' section, found {sorted(data)}")
    sec = from_dict(SecuritySection, data["security"], "security")
    missing = [k for k, v in vars(sec).items() if not v]
    if missing:
        raise ConfigError(f"security: {path}: missing {', '.join('security.' + k for k in missing)}")
    here = path.parent
    return Credentials(here / sec.ca, here / sec.cert, here / sec.key, sec.user, here / sec.password_file).check()


def _private_dir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    path.chmod(0o700)
    return path


def _write(path: Path, data: bytes, secret: bool = False) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if secret else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def make_loopback_credentials(directory: str | Path, names: list[str]) -> tuple[RouterCredentials, dict[str, Credentials]]:
    """A throwaway CA, a router certificate for 127.0.0.1/localhost, and per-name client files."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    for name in names:
        check_name(name)
    if len(set(names)) != len(names):
        raise ConfigError(f"security: duplicate identities in {names}")
    root = _private_dir(Path(directory))
    now = datetime.datetime.now(datetime.timezone.utc)
    not_before, not_after = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=_VALID_DAYS)

    def cn(text: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, text)])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = cn(f"ir2swarm throwaway CA {secrets.token_hex(4)}")
    ca_cert = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
               .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(not_before).not_valid_after(not_after)
               .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
               .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False, key_encipherment=False,
                                            data_encipherment=False, key_agreement=False, key_cert_sign=True,
                                            crl_sign=True, encipher_only=False, decipher_only=False), critical=True)
               .sign(ca_key, hashes.SHA256()))
    ca_pem = ca_cert.public_bytes(serialization.Encoding.PEM)

    def leaf(name: str, server: bool) -> tuple[bytes, bytes]:
        key = ec.generate_private_key(ec.SECP256R1())
        b = (x509.CertificateBuilder().subject_name(cn(name)).issuer_name(ca_name)
             .public_key(key.public_key()).serial_number(x509.random_serial_number())
             .not_valid_before(not_before).not_valid_after(not_after)
             .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
             .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH if server
                                                   else ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False))
        # rustls checks names against the subject alternative names only (never the common name)
        alt = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))] if server \
            else [x509.DNSName(name)]
        cert = b.add_extension(x509.SubjectAlternativeName(alt), critical=False).sign(ca_key, hashes.SHA256())
        key_pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                    serialization.NoEncryption())
        return cert.public_bytes(serialization.Encoding.PEM), key_pem

    rdir = _private_dir(root / ROUTER)
    cert, key = leaf("ir2swarm-router", server=True)
    _write(rdir / "ca.pem", ca_pem)
    _write(rdir / "cert.pem", cert)
    _write(rdir / "key.pem", key, secret=True)
    clients, users = {}, []
    for name in names:
        d = _private_dir(root / name)
        cert, key = leaf(name, server=False)
        password = secrets.token_urlsafe(24)
        _write(d / "ca.pem", ca_pem)
        _write(d / "cert.pem", cert)
        _write(d / "key.pem", key, secret=True)
        _write(d / "user", name.encode())
        _write(d / "password", password.encode(), secret=True)
        users.append(f"{name}:{password}\n")
        clients[name] = Credentials(d / "ca.pem", d / "cert.pem", d / "key.pem", name, d / "password")
    _write(rdir / "users.txt", "".join(users).encode(), secret=True)
    router = RouterCredentials(rdir / "ca.pem", rdir / "cert.pem", rdir / "key.pem", rdir / "users.txt")
    return router, clients


# -- the router's access control -----------------------------------------------------------------

_SEND = ["put"]
_SUBSCRIBE = ["declare_subscriber"]


@dataclass(frozen=True)
class DriverKeys:
    """Key templates of a hardware robot's own stack ({id}: the robot id), as robot_agent.hardware."""

    pose: str = "robot{id}/pose"
    grid: str = "robot{id}/map"
    goal: str = "robot{id}/goal"

    def of(self, k: int) -> tuple[str, str, str]:
        return tuple(t.replace("{id}", str(k)) for t in (self.pose, self.grid, self.goal))


def identity_keys(run: str, name: str, drivers: DriverKeys = DriverKeys()) -> dict[str, list[str]]:
    """What one identity may do with data keys, by direction at the router: `send` (its puts),
    `receive` (its subscriptions in, the matching samples out), `serve` (its own queryable: the
    queries in, its replies out) and `ask` (queries it may send, the replies back); `token` is the
    one liveliness token it may declare."""
    check_name(name)
    keys = wire.Keys(run)
    b = keys.base
    role, _, ident = name.partition("-")
    token = [keys.token(role, ident or 0)]
    if role == "world":
        return {"send": [f"{b}/world/obs/*", keys.links, keys.progress, keys.control],
                "receive": [keys.decision("*")], "serve": [], "ask": [], "token": token}
    if role == "broker":
        return {"send": [f"{b}/radio/rx/*"], "receive": [keys.tx("*"), keys.links, keys.control],
                "serve": [], "ask": [], "token": token}
    k = int(ident)
    pose, grid, goal = drivers.of(k)
    if role == "driver":
        return {"send": [pose, grid], "receive": [goal], "serve": [], "ask": [], "token": token}
    return {"send": [keys.decision(k), keys.tx(k), keys.team("*", k), goal],
            "receive": [keys.obs(k), keys.rx(k), keys.control, keys.team(k, "*"), pose, grid],
            # a robot answers only for itself; it may ask any teammate, but only as itself (the asker
            # is the key's last part), and the teammate answers only while the two are connected
            "serve": [keys.resync(k)], "ask": [f"{b}/robot/*/resync/{k}"], "token": token}


def acl_rules(run: str, names: list[str], drivers: DriverKeys = DriverKeys()) -> dict:
    """The router's `access_control` section: default deny, one subject per identity (user name
    AND certificate common name), and allow rules from `identity_keys`."""
    rules, subjects, policies = [], [], []
    tokens = f"{wire.LIVELINESS_PREFIX}/{wire.check_run_id(run)}/**"
    for name in names:
        allowed = identity_keys(run, name, drivers)

        def rule(what: str, messages: list[str], flow: str, key_exprs: list[str]) -> None:
            if key_exprs:
                rules.append({"id": f"{name}:{what}", "permission": "allow", "flows": [flow],
                              "messages": messages, "key_exprs": key_exprs})

        rule("send", _SEND, "ingress", allowed["send"])
        # a publisher sends only once it knows of a matching subscriber: let it learn of them
        # (a declaration carries a key expression, no data)
        space = f"{wire.DATA_PREFIX}/{run}/"
        rule("listeners", _SUBSCRIBE, "egress", [space + "**"] + [k for k in allowed["send"] if not k.startswith(space)])
        rule("subscribe", _SUBSCRIBE, "ingress", allowed["receive"])
        rule("deliver", _SEND, "egress", allowed["receive"])
        rule("serve", ["declare_queryable", "reply"], "ingress", allowed["serve"])
        rule("asked", ["query"], "egress", allowed["serve"])
        rule("ask", ["query"], "ingress", allowed["ask"])
        rule("answered", ["reply"], "egress", allowed["ask"])
        rule("token", ["liveliness_token"], "ingress", allowed["token"])
        # who is up is no secret: world, broker and robots all watch every token of the run
        rule("watch", ["declare_liveliness_subscriber", "liveliness_query"], "ingress", [tokens])
        rule("seen", ["liveliness_token"], "egress", [tokens])
        subjects.append({"id": name, "usernames": [name], "cert_common_names": [name]})
        policies.append({"id": name, "subjects": [name], "rules": [r["id"] for r in rules if r["id"].startswith(f"{name}:")]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


# -- zenoh configuration -------------------------------------------------------------------------

CONNECT_TIMEOUT_MS = 10_000  # a refused login looks like a router that never answers: give up, loudly


def tls_endpoint(endpoint: str) -> str:
    """The same host and port over TLS: tcp/127.0.0.1:7447 -> tls/127.0.0.1:7447."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or proto not in ("tcp", "tls"):
        raise ConfigError(f"endpoint {endpoint!r}: expected tcp/HOST:PORT")
    return f"tls/{rest}"


def _insert(conf, path: str, value) -> None:
    conf.insert_json5(path, json.dumps(value))


def _check_tls(endpoint: Optional[str], what: str) -> None:
    if endpoint and not endpoint.startswith("tls/"):
        raise ConfigError(f"{what} {endpoint!r}: a secure session needs a tls/HOST:PORT endpoint")


def apply_client(conf, creds: Credentials, connect: Optional[str], timeout_ms: Optional[int] = None) -> None:
    """Client side: verify the router against our CA (name included), show our certificate, log in."""
    _check_tls(connect, "--connect")
    tls = "transport/link/tls"
    _insert(conf, f"{tls}/root_ca_certificate", str(creds.ca))
    _insert(conf, f"{tls}/enable_mtls", True)
    _insert(conf, f"{tls}/connect_certificate", str(creds.cert))
    _insert(conf, f"{tls}/connect_private_key", str(creds.key))
    _insert(conf, f"{tls}/verify_name_on_connect", True)
    _insert(conf, "transport/auth/usrpwd/user", creds.user)
    _insert(conf, "transport/auth/usrpwd/password", creds.password())
    _insert(conf, "connect/timeout_ms", int(CONNECT_TIMEOUT_MS if timeout_ms is None else timeout_ms))


@dataclass(frozen=True)
class RouterSecurity:
    creds: RouterCredentials
    access_control: dict

    def apply(self, conf, listen: Optional[str]) -> None:
        """Router side: TLS only, clients must show a certificate of our CA and log in; ACL on."""
        _check_tls(listen, "listen endpoint")
        tls = "transport/link/tls"
        _insert(conf, f"{tls}/root_ca_certificate", str(self.creds.ca))
        _insert(conf, f"{tls}/listen_certificate", str(self.creds.cert))
        _insert(conf, f"{tls}/listen_private_key", str(self.creds.key))
        _insert(conf, f"{tls}/enable_mtls", True)
        _insert(conf, "transport/auth/usrpwd/dictionary_file", str(self.creds.users_file))
        _insert(conf, "access_control", self.access_control)


def apply(conf, security, connect: Optional[str], listen: Optional[str]) -> None:
    """Security settings for `ir2swarm.runtime.session.session_config`."""
    if isinstance(security, Credentials):
        apply_client(conf, security, connect)
    elif isinstance(security, RouterSecurity):
        security.apply(conf, listen)
    else:
        raise TypeError(f"security: expected Credentials or RouterSecurity, got {type(security).__name__}")
