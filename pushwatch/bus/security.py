"""Credentials and certificates for the secured deploy profiles (``deploy/``).

- :func:`install_secured_profile` copies the user/password profile (``router-secured.json5``,
  ``hosts/*.json5``) into a folder with a fresh random password in place of every
  ``CHANGE-ME-<user>``, and writes the router's ``users.txt``.
- :func:`install_mtls_profile` copies the mutual-TLS profile (``mtls/``) and makes its
  certificates with :func:`make_test_pki`: a throw-away certificate authority, a router
  certificate and one client certificate per process whose common name (CN) is the process
  name, which is what the router's access-control list matches.

The identities are the services (``sim``, ``recorder``, ``viewer``) and every robot of a team:
by default the table form's three (``watcher``, ``pusher_l``, ``pusher_r``), else the
scenario's ``[[robots]]`` (``--scenario``: spares, any robot id). Each robot gets a password or
a certificate, a client config (its shipped ``hosts/<id>.json5``, else ``hosts/robot.json5.in``
made for it) and its own entries in the router's access-control list (team_acl.py).

The templates name their files relative to one folder (``users.txt``, ``certs/ca.pem``); the
installed copies name them by absolute path, so a process may run from any directory.
Private keys and files holding passwords are written with mode 0600.

This module imports no Zenoh; it writes files only. From the command line::

    python -m pushwatch.bus.security credentials --deploy deploy --out /etc/pushwatch \\
        --scenario paper_static_spare
    python -m pushwatch.bus.security mtls --deploy deploy --out /etc/pushwatch \\
        --router-host router.lab --router-host 192.0.2.10
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import os
import re
import secrets
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from bus_schemas.files import ConfigError
from bus_schemas.scenario import LEGACY_TEAM, RobotSpec, Scenario
from bus_schemas.scenario import load as load_scenario
from pushwatch.bus.team_acl import Member, TemplateError, with_team

if TYPE_CHECKING:  # imported where certificates are made: passwords need no cryptography
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import ec

# The identities that are no robot, and every identity of the table form's team (the router's
# own user comes on top).
SERVICES = ("sim", "recorder", "viewer")
PROCESSES = ("sim", "watcher", "pusher_l", "pusher_r", "recorder", "viewer")
ROUTER = "router"
LEGACY_MEMBERS = tuple(Member(name, frozenset({cap})) for name, cap, _ in LEGACY_TEAM)
ROBOT_TEMPLATE = "robot.json5.in"  # hosts/: a robot's client config, @ROBOT@ its id
PLACEHOLDER = re.compile(r"CHANGE-ME-([A-Za-z0-9_]+)")
DEFAULT_ROUTER_HOSTS = ("localhost", "127.0.0.1", "::1")
_RELATIVE_FILE = re.compile(r'"((?:certs/[^"]+)|users\.txt)"')


class ProfileError(Exception):
    """A template is missing or incomplete; the message is one line for the user."""


def new_password() -> str:
    """24 URL-safe characters (144 random bits): no ':' (the dictionary separator), no quotes."""
    return secrets.token_urlsafe(18)


def new_credentials(users: Iterable[str] = (ROUTER, *PROCESSES)) -> dict[str, str]:
    return {user: new_password() for user in users}


def members_of(team: Iterable[RobotSpec], team_name: str = "") -> tuple[Member, ...]:
    """The robots of a scenario's team as identities (team_acl.Member), in its order;
    ``team_name``: the team's in a scenario of several (its keys' prefix)."""
    return tuple(Member(robot.id, frozenset(robot.capabilities), team_name) for robot in team)


def world_members(scenario: Scenario) -> tuple[Member, ...]:
    """Every robot of the scenario's world as an identity, team after team (ids are unique
    across the world: scenario_checks)."""
    return tuple(
        member
        for world in scenario.team_worlds()
        for member in members_of(world.scenario.team, world.name)
    )


def scenario_members(name_or_path: str) -> tuple[Member, ...]:
    """The robots of a shipped scenario or a scenario file, every team's; ProfileError (one
    line) if it cannot be loaded."""
    try:
        return world_members(load_scenario(name_or_path))
    except ConfigError as err:
        raise ProfileError(str(err)) from None


def identities(team: Sequence[Member]) -> tuple[str, ...]:
    """Every identity of a profile for ``team``: the services, then the robots."""
    for robot in team:
        if robot.id in (ROUTER, *SERVICES):
            raise ProfileError(f"robot {robot.id!r}: the name of a service's identity")
    return (*SERVICES, *(robot.id for robot in team))


def _router(src: Path, team: Sequence[Member], identity_field: str) -> str:
    try:
        return with_team(_template(src), team, identity_field)
    except TemplateError as err:
        raise ProfileError(f"{src}: {err}") from None


def _hosts(folder: Path, team: Sequence[Member]) -> list[tuple[str, str]]:
    """(file name, template text) of every client config a profile for ``team`` installs: each
    service's, and each robot's (its own file, else the robot template made for it)."""
    found = []
    for name in identities(team):
        own = folder / f"{name}.json5"
        if own.is_file() or name in SERVICES:
            found.append((own.name, _template(own)))
        else:
            text = _template(folder / ROBOT_TEMPLATE).replace("@ROBOT@", name)
            found.append((own.name, text))
    return found


def render(template: str, passwords: Mapping[str, str], folder: Path) -> str:
    """A template with its placeholders replaced and its relative file names made absolute."""

    def password(match: re.Match[str]) -> str:
        user = match.group(1)
        if user not in passwords:
            raise ProfileError(f"no password for user {user!r}")
        return passwords[user]

    text = PLACEHOLDER.sub(password, template)
    return _RELATIVE_FILE.sub(lambda mt: f'"{(folder / mt.group(1)).as_posix()}"', text)


def _write_private(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as stream:
        stream.write(data)
    os.chmod(path, 0o600)  # also when the file existed with looser bits


def _template(path: Path) -> str:
    try:
        return path.read_text()
    except OSError as err:
        raise ProfileError(f"{path}: cannot read the template: {err.strerror}") from None


@dataclass(frozen=True)
class Profile:
    """An installed profile: where its files are, and the passwords it was given."""

    folder: Path
    router_config: Path
    passwords: dict[str, str]

    def client_config(self, process: str) -> Path:
        return self.folder / "hosts" / f"{process}.json5"


def _write_rendered(
    texts: Sequence[tuple[Path, str]], passwords: Mapping[str, str], out: Path
) -> None:
    for dst, text in texts:
        _write_private(dst, render(text, passwords, out).encode())


def install_secured_profile(
    deploy_dir: Path,
    out: Path,
    passwords: Mapping[str, str] | None = None,
    team: Sequence[Member] = LEGACY_MEMBERS,
) -> Profile:
    """Install the user/password profile of ``deploy_dir`` into ``out`` (created if needed),
    with an identity for every robot of ``team`` (by default the table form's three)."""
    out = out.absolute()
    names = identities(team)
    creds = dict(passwords) if passwords is not None else new_credentials((ROUTER, *names))
    router = _router(deploy_dir / "router-secured.json5", team, "usernames")
    texts = [(out / "router-secured.json5", router)]
    texts += [(out / "hosts" / name, text) for name, text in _hosts(deploy_dir / "hosts", team)]
    _write_rendered(texts, creds, out)
    users = "".join(f"{user}:{pw}\n" for user, pw in creds.items() if user != ROUTER)
    _write_private(out / "users.txt", users.encode())
    return Profile(out, out / "router-secured.json5", creds)


def install_mtls_profile(
    deploy_dir: Path,
    out: Path,
    router_hosts: Sequence[str] = DEFAULT_ROUTER_HOSTS,
    team: Sequence[Member] = LEGACY_MEMBERS,
) -> Profile:
    """Install the mutual-TLS profile of ``deploy_dir/mtls`` into ``out``, with new certificates
    for every identity (every robot of ``team``: by default the table form's three)."""
    out = out.absolute()
    src = deploy_dir / "mtls"
    router = _router(src / "router.json5", team, "cert_common_names")
    texts = [(out / "router-mtls.json5", router)]
    texts += [(out / "hosts" / name, text) for name, text in _hosts(src / "hosts", team)]
    _write_rendered(texts, {}, out)
    make_test_pki(out / "certs", identities(team), router_hosts=router_hosts)
    return Profile(out, out / "router-mtls.json5", {})


# ---- certificates


@dataclass(frozen=True)
class Pki:
    """A certificate authority and the certificates it issued, as PEM files in one folder."""

    folder: Path

    @property
    def ca(self) -> Path:
        return self.folder / "ca.pem"

    def cert(self, name: str) -> Path:
        return self.folder / f"{name}.pem"

    def key(self, name: str) -> Path:
        return self.folder / f"{name}.key"


def _name(common_name: str) -> x509.Name:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "pushwatch"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def _san(hosts: Iterable[str]) -> x509.SubjectAlternativeName:
    from cryptography import x509

    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return x509.SubjectAlternativeName(names)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _builder(
    subject: x509.Name, issuer: x509.Name, public: ec.EllipticCurvePublicKey, days: int
) -> x509.CertificateBuilder:
    from cryptography import x509

    now = dt.datetime.now(dt.UTC)
    return (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(issuer)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(hours=1))
        .not_valid_after(now + dt.timedelta(days=days))
    )


def make_test_pki(
    folder: Path,
    clients: Iterable[str] = PROCESSES,
    *,
    router_hosts: Sequence[str] = DEFAULT_ROUTER_HOSTS,
    valid_days: int = 365,
    ca_name: str = "pushwatch test CA",
) -> Pki:
    """A fresh CA (``ca.pem``, ``ca.key``), ``router.pem`` for ``router_hosts`` (the names and
    addresses clients connect to: TLS checks them), and ``<client>.pem`` with CN=<client>."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    pki = Pki(folder.absolute())
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_subject = _name(ca_name)
    ca_cert = (
        _builder(ca_subject, ca_subject, ca_key.public_key(), valid_days)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), False)
        .sign(ca_key, hashes.SHA256())
    )
    folder.mkdir(parents=True, exist_ok=True)
    pki.ca.write_bytes(ca_cert.public_bytes(serialization.Encoding.PEM))
    _write_private(folder / "ca.key", _key_pem(ca_key))

    def issue(name: str, usage: x509.ObjectIdentifier, hosts: Sequence[str]) -> None:
        key = ec.generate_private_key(ec.SECP256R1())
        builder = (
            _builder(_name(name), ca_subject, key.public_key(), valid_days)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
            .add_extension(
                x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), False
            )
        )
        if hosts:
            builder = builder.add_extension(_san(hosts), critical=False)
        cert = builder.sign(ca_key, hashes.SHA256())
        pki.cert(name).write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_private(pki.key(name), _key_pem(key))

    issue(ROUTER, ExtendedKeyUsageOID.SERVER_AUTH, router_hosts)
    for client in clients:
        issue(client, ExtendedKeyUsageOID.CLIENT_AUTH, ())
    return pki


def common_name(cert_pem: Path) -> str:
    """The CN of a PEM certificate (what the router's ACL matches in ``cert_common_names``)."""
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    cert = x509.load_pem_x509_certificate(cert_pem.read_bytes())
    value = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
    return value if isinstance(value, str) else value.decode()


# ---- command line


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m pushwatch.bus.security",
        description="Install pushwatch's secured Zenoh profiles with fresh secrets.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    cred = sub.add_parser("credentials", help="user/password profile with random passwords")
    mtls = sub.add_parser("mtls", help="mutual-TLS profile with a fresh test CA and certificates")
    for p in (cred, mtls):
        p.add_argument("--deploy", type=Path, default=Path("deploy"), help="templates (deploy/)")
        p.add_argument(
            "--out", type=Path, required=True, help="where to write, e.g. /etc/pushwatch"
        )
        p.add_argument(
            "--scenario",
            metavar="NAME_OR_FILE",
            help="an identity for every robot of this scenario's team (spares, any id); "
            "default: the table form's watcher, pusher_l, pusher_r",
        )
    mtls.add_argument(
        "--router-host",
        action="append",
        metavar="NAME_OR_IP",
        help="a name or address clients use to reach the router (repeatable; the router "
        f"certificate is valid for these only; default {', '.join(DEFAULT_ROUTER_HOSTS)})",
    )
    args = parser.parse_args(argv)
    try:
        team = LEGACY_MEMBERS if args.scenario is None else scenario_members(args.scenario)
        if args.command == "credentials":
            profile = install_secured_profile(args.deploy, args.out, team=team)
        else:
            hosts = tuple(args.router_host or DEFAULT_ROUTER_HOSTS)
            profile = install_mtls_profile(args.deploy, args.out, hosts, team=team)
    except (ProfileError, OSError) as err:
        print(f"pushwatch security: {err}", file=sys.stderr)
        return 2
    print(f"wrote {profile.router_config} and {profile.folder / 'hosts'}/*.json5", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
