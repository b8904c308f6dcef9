"""``python -m rant.security generate``: credentials, access control and TLS for a mission.

Writes one Zenoh json5 file per role into a folder that ``launch.py --secure DIR`` uses as
``DIR/{role}.json5`` (roles ``world``, ``supervisor``, ``agent-K``, ``observer``):

- user/password authentication for every role (random passwords from :mod:`secrets`);
  the two listeners (world, supervisor) check them against ``credentials.txt``;
- an ``access_control`` block at the world and the supervisor, default deny, that lets
  each role exchange exactly the keys of :mod:`rant.core.keys` its process uses;
- ``router.json5`` for a zenohd router that carries the run between sites: the same
  credentials checked and the same rules enforced in the router (see ``router_grants``);
- with ``--tls``: a throw-away local CA, one certificate per role (CN = role), mutual TLS,
  certificates inlined as base64 so a role's file is all a remote host needs.

Keys are rooted at ``rant/*/`` (any run id) unless ``--run-id`` pins them to one run. Why
the rules look as they do, and what they do not protect, is in ``docs/multihost.md``.
"""

from __future__ import annotations

import argparse
import base64
import datetime
import ipaddress
import json
import os
import secrets
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rant.core.keys import Keys

CREDENTIALS = "credentials.txt"
MANIFEST = "manifest.json"
LISTENERS = ("world", "supervisor")

# ACL message kinds of Zenoh 1.x (zenoh-config AclMessage).
PUT = "put"
SUB = "declare_subscriber"
TOKEN = "liveliness_token"
LSUB = "declare_liveliness_subscriber"
LQUERY = "liveliness_query"
QUERY = "query"
QUERYABLE = "declare_queryable"
REPLY = "reply"
ROUTER = "router"  # a zenohd router's role: router.json5, its password, its certificate

Grants = dict[str, list[str]]  # ACL message kind -> key expressions (relative to the root)


@dataclass
class Flows:
    """What one remote role may send us (ingress) and we may send it (egress)."""

    ingress: Grants = field(default_factory=dict)
    egress: Grants = field(default_factory=dict)


def agent_role(robot: int) -> str:
    """The role (and user name, certificate CN, file stem) of robot ``robot``'s agent."""
    return f"agent-{robot}"


def roles(robots: int) -> list[str]:
    """Every role of a team of ``robots``."""
    return ["world", "supervisor", "observer", *(agent_role(r) for r in range(robots))]


def _keys(root: str) -> Keys:
    keys = Keys("x")
    keys.root = root  # "rant/*" is not a run id, but every Keys method only prefixes it
    return keys


def _agent_subscriptions(k: Keys, r: int) -> list[str]:
    """The subscriptions agent ``r`` declares (agent/process.py): nothing else is let in."""
    return [k.sensors(r), k.radio_down(r), k.stop(), k.env(), k.hello("*")]


def _observer() -> Flows:
    """Read-only view of everything a listener publishes (launcher progress, evaluator)."""
    return Flows(ingress={SUB: ["**"], LSUB: ["**"], LQUERY: ["**"]},
                 egress={PUT: ["**"], TOKEN: ["**"]})


def world_grants(k: Keys, robots: int) -> dict[str, Flows]:
    """Remote role -> allowed flows, as enforced by the world (world/process.py)."""
    alive = f"{k.root}/alive/**"
    out = {
        "supervisor": Flows(
            ingress={PUT: [k.supervisor_done(), k.ready("supervisor")],
                     SUB: [k.tick(), k.resync(), k.stop(), k.hello("world"), k.radio_up("*")],
                     TOKEN: [k.alive("supervisor")], LSUB: [alive], LQUERY: [alive]},
            # A restarted supervisor gets the tick in progress on the world's own key.
            egress={PUT: [k.tick(), k.resync(), k.stop(), k.hello("world")],
                    SUB: [k.cmd("*"), k.supervisor_done(), f"{k.root}/clock/ready/**"],
                    TOKEN: [alive], LSUB: [alive], LQUERY: [alive]}),
        "observer": _observer(),
    }
    for r in range(robots):
        watch = [k.alive("world"), k.alive("supervisor")]
        # The run's config (rant.net.runconfig): an agent may ask for it; and it may hand
        # in its own outputs at the end (rant.net.outputs: a query carrying its files on
        # outputs/K, answered on that key only). The world's one queryable spans
        # outputs/*, so its declaration may reach every agent; queries and replies may not.
        out[agent_role(r)] = Flows(
            ingress={PUT: [k.cmd(r), k.ready("agent", r)], SUB: _agent_subscriptions(k, r),
                     TOKEN: [k.alive("agent", r)], LSUB: watch, LQUERY: watch,
                     QUERY: [k.config(), k.outputs(r)]},
            egress={PUT: [k.sensors(r), k.hello("world"), k.stop()],
                    SUB: [k.cmd("*"), f"{k.root}/clock/ready/**"],
                    TOKEN: [k.alive("world")], LSUB: [alive], LQUERY: [alive],
                    QUERYABLE: [k.config(), k.outputs("*")],
                    REPLY: [k.config(), k.outputs(r)]})
    return out


def supervisor_grants(k: Keys, robots: int) -> dict[str, Flows]:
    """Remote role -> allowed flows, as enforced by the supervisor (supervisor/process.py)."""
    alive = f"{k.root}/alive/**"
    out = {
        "world": Flows(
            ingress={PUT: [k.tick(), k.resync(), k.stop(), k.hello("world")],
                     SUB: [k.cmd("*"), k.supervisor_done(), f"{k.root}/clock/ready/**"],
                     TOKEN: [k.alive("world")], LSUB: [alive], LQUERY: [alive]},
            egress={PUT: [k.supervisor_done(), k.ready("supervisor")],
                    SUB: [k.tick(), k.resync(), k.radio_up("*"), k.stop(), k.hello("world")],
                    TOKEN: [k.alive("supervisor")], LSUB: [alive], LQUERY: [alive]}),
        "observer": _observer(),
    }
    for r in range(robots):
        watch = [k.alive("world"), k.alive("supervisor")]
        out[agent_role(r)] = Flows(
            # An agent's wheel commands reach the supervisor relayed in the world's TICK.
            ingress={PUT: [k.radio_up(r)], SUB: _agent_subscriptions(k, r),
                     TOKEN: [k.alive("agent", r)], LSUB: watch, LQUERY: watch},
            egress={PUT: [k.radio_down(r), k.env(), k.hello("supervisor")],
                    SUB: [k.radio_up("*")],
                    TOKEN: [k.alive("supervisor")], LSUB: [alive], LQUERY: [alive]})
    return out


def _union(into: Grants, more: Grants) -> None:
    for message, keys in more.items():
        into[message] = sorted({*into.get(message, []), *keys})


def router_grants(k: Keys, robots: int) -> dict[str, Flows]:
    """Remote role -> allowed flows at a zenohd router that carries the whole run.

    A role may send the router what it may send either listener, and what a listener may
    send any role; it may receive what either listener may send it, and (a listener) what
    any role may send it. So the router enforces the listeners' rules on every link.
    """
    listeners = {"world": world_grants(k, robots), "supervisor": supervisor_grants(k, robots)}
    out: dict[str, Flows] = {}
    for role in roles(robots):
        flows = Flows()
        for name, grants in listeners.items():
            if role in grants:
                _union(flows.ingress, grants[role].ingress)
                _union(flows.egress, grants[role].egress)
            if role == name:
                for other in grants.values():
                    _union(flows.ingress, other.egress)
                    _union(flows.egress, other.ingress)
        out[role] = flows
    return out


def _via_router(k: Keys, robots: int, grants: dict[str, Flows]) -> Flows:
    """What a listener lets a router's link carry: every agent's and the observer's flows
    (the router checks each of them per agent; the listener cannot tell them apart)."""
    flows = Flows()
    for role, f in grants.items():
        if role == "observer" or role.startswith("agent-"):
            _union(flows.ingress, f.ingress)
            _union(flows.egress, f.egress)
    return flows


def _absolute(root: str, key: str) -> str:
    return f"{root}/{key}" if key == "**" else key


def access_control(grants: dict[str, Flows], subjects: dict[str, dict[str, Any]],
                   root: str) -> dict[str, Any]:
    """The ``access_control`` block: default deny, one allow rule per (role, flow, kind)."""
    rules: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role, flows in grants.items():
        ids = []
        for flow, table in (("ingress", flows.ingress), ("egress", flows.egress)):
            for message, keys in table.items():
                rule_id = f"{role}:{flow}:{message}"
                rules.append({"id": rule_id, "permission": "allow", "flows": [flow],
                              "messages": [message],
                              "key_exprs": sorted({_absolute(root, x) for x in keys})})
                ids.append(rule_id)
        policies.append({"id": role, "rules": ids, "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": role, **subjects[role]} for role in grants],
            "policies": policies}


@dataclass(frozen=True)
class Tls:
    """PEM material of the local CA and every role (base64 of PEM, as Zenoh inlines it)."""

    ca: str
    certs: dict[str, tuple[str, str]]  # role -> (certificate, private key)


def _b64(pem: bytes) -> str:
    return base64.b64encode(pem).decode()


def make_tls(role_names: Iterable[str], hosts: Sequence[str], days: int) -> Tls:
    """A local CA and one ECDSA P-256 certificate per role, CN = role, signed by the CA.

    Every certificate is valid for ``localhost``, ``127.0.0.1`` and ``hosts`` (the names or
    addresses agents dial), for client and server use, because a listener also connects.
    """
    try:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    except ImportError as exc:  # pragma: no cover - a main dependency (pyproject.toml)
        raise RuntimeError("--tls needs the 'cryptography' package (a dependency of RANT: "
                           "python -m pip install -e . installs it)") from exc

    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(hours=1), now + datetime.timedelta(days=days)

    def name(cn: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "RANT"),
                          x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = name(f"RANT local CA {secrets.token_hex(4)}")
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(start).not_valid_after(end)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                       crl_sign=True, content_commitment=False,
                                       key_encipherment=False, data_encipherment=False,
                                       key_agreement=False, encipher_only=False,
                                       decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    alt: list[x509.GeneralName] = []
    for host in ["localhost", "127.0.0.1", *hosts]:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            alt.append(x509.DNSName(host))
    certs: dict[str, tuple[str, str]] = {}
    for role in role_names:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder().subject_name(name(role)).issuer_name(ca_name)
                .public_key(key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(start).not_valid_after(end)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None),
                               critical=True)
                .add_extension(x509.SubjectAlternativeName(alt), critical=False)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]),
                               critical=False)
                .sign(ca_key, hashes.SHA256()))
        key_pem = key.private_bytes(serialization.Encoding.PEM,
                                    serialization.PrivateFormat.PKCS8,
                                    serialization.NoEncryption())
        certs[role] = (_b64(cert.public_bytes(serialization.Encoding.PEM)), _b64(key_pem))
    return Tls(_b64(ca.public_bytes(serialization.Encoding.PEM)), certs)


def _zid() -> str:
    """A Zenoh id: 128-bit lowercase hex without leading zero."""
    return format(secrets.randbits(127) | (1 << 127), "x")


def role_config(role: str, passwords: dict[str, str], robots: int, root: str,
                credentials: Path, world_zid: str, tls: Tls | None,
                router_zid: str = "") -> dict[str, Any]:
    """The json5 document (plain JSON) of ``role``."""
    usrpwd: dict[str, Any] = {"user": role, "password": passwords[role]}
    conf: dict[str, Any] = {
        # Never listen unless the launcher says where: without this, a Zenoh peer given a
        # config file listens on tcp/[::]:0, and an agent would accept anyone's links.
        "listen": {"endpoints": []},
        "transport": {"auth": {"usrpwd": usrpwd}},
    }
    if role == "world":
        conf["id"] = world_zid  # the supervisor recognises its outbound link by it
    if role == ROUTER:
        conf["id"] = router_zid  # the listeners recognise the router's link by it
        conf["mode"] = "router"
        # zenohd listens where agents can reach it; edit the address, keep the protocol.
        conf["listen"] = {"endpoints": [f"{'tls' if tls is not None else 'tcp'}/0.0.0.0:7447"]}
    if tls is not None:
        cert, key = tls.certs[role]
        link: dict[str, Any] = {"root_ca_certificate_base64": tls.ca, "enable_mtls": True,
                                "verify_name_on_connect": True,
                                "connect_certificate_base64": cert,
                                "connect_private_key_base64": key}
        if role in (*LISTENERS, ROUTER):
            link |= {"listen_certificate_base64": cert, "listen_private_key_base64": key}
        conf["transport"]["link"] = {"protocols": ["tls"], "tls": link}
    if role in (*LISTENERS, ROUTER):
        usrpwd["dictionary_file"] = str(credentials)
        k = _keys(root)
        subjects: dict[str, dict[str, Any]] = {}
        for other in [*roles(robots), ROUTER]:
            subjects[other] = {"usernames": [other]}
            if tls is not None:
                subjects[other]["cert_common_names"] = [other]
        # The supervisor dialled the world, so Zenoh reports no user name on that link (the
        # opener authenticates, not the listener): it is known by its certificate with TLS,
        # by its pinned Zenoh id without (a limit: see docs/multihost.md).
        subjects["world"] = ({"cert_common_names": ["world"]} if tls is not None
                             else {"zids": [world_zid]})
        # The same holds for a listener's link to a router it dialled.
        subjects[ROUTER] = ({"cert_common_names": [ROUTER]} if tls is not None
                            else {"zids": [router_zid]})
        if role == ROUTER:
            subjects["world"] = {"usernames": ["world"], **(
                {"cert_common_names": ["world"]} if tls is not None else {})}
            grants = router_grants(k, robots)
        else:
            grants = world_grants(k, robots) if role == "world" else supervisor_grants(k, robots)
            grants[ROUTER] = _via_router(k, robots, grants)
        conf["access_control"] = access_control(grants, subjects, root)
    return conf


def _write_secret(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)


def generate(out: Path, robots: int, *, tls: bool = False, run_id: str | None = None,
             hosts: Sequence[str] = (), days: int = 30) -> list[Path]:
    """Write credentials, per-role configs (and TLS material) into ``out``; the paths."""
    root = Keys(run_id).root if run_id else "rant/*"
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    out.chmod(0o700)
    names = [*roles(robots), ROUTER]
    passwords = {name: secrets.token_urlsafe(24) for name in names}
    credentials = out / CREDENTIALS
    _write_secret(credentials, "".join(f"{n}:{passwords[n]}\n" for n in names))
    material = make_tls(names, hosts, days) if tls else None
    world_zid, router_zid = _zid(), _zid()
    written = [credentials]
    for name in names:
        conf = role_config(name, passwords, robots, root, credentials, world_zid, material,
                           router_zid)
        path = out / f"{name}.json5"
        _write_secret(path, json.dumps(conf, indent=1) + "\n")
        written.append(path)
    if material is not None:  # the CA alone, for tools (openssl s_client) and other peers
        (out / "ca.pem").write_bytes(base64.b64decode(material.ca))
        written.append(out / "ca.pem")
    manifest = {"robots": robots, "key_root": root, "tls": tls, "hosts": list(hosts),
                "roles": names, "world_zid": world_zid, "router_zid": router_zid,
                "router": f"{ROUTER}.json5"}
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return [*written, out / MANIFEST]


def build_parser() -> argparse.ArgumentParser:
    """``python -m rant.security`` flags."""
    p = argparse.ArgumentParser(prog="python -m rant.security", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="write DIR/{role}.json5 for launch.py --secure DIR")
    g.add_argument("--robots", type=int, required=True, help="team size N (agent-0..N-1)")
    g.add_argument("--out", required=True, metavar="DIR", help="folder to write (created)")
    g.add_argument("--tls", action="store_true",
                   help="also mutual TLS with a local CA (launch.py --secure DIR then "
                        "listens on TLS by itself)")
    g.add_argument("--run-id", help="pin every rule to rant/<run_id>/ (default: rant/*/)")
    g.add_argument("--host", action="append", default=[], metavar="NAME_OR_IP",
                   help="extra name or address the certificates are valid for (the host "
                        "agents dial); repeat as needed")
    g.add_argument("--days", type=int, default=30, help="certificate lifetime (days)")
    g.add_argument("--force", action="store_true", help="overwrite an existing folder")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry; bad arguments exit 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.robots < 1:
        parser.error(f"--robots must be at least 1, got {args.robots}")
    if args.days < 1:
        parser.error(f"--days must be at least 1, got {args.days}")
    if args.run_id is not None:
        try:
            Keys(args.run_id)
        except ValueError as exc:
            parser.error(f"--run-id: {exc}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        parser.error(f"--out {out} exists and is not a folder")
    if (out / "world.json5").exists() and not args.force:
        parser.error(f"--out {out} already holds a generated set; add --force to replace it")
    try:
        paths = generate(out, args.robots, tls=args.tls, run_id=args.run_id,
                         hosts=args.host, days=args.days)
    except RuntimeError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {len(paths)} files to {out.resolve()}; run: python launch.py --secure {out}"
          f" (a zenohd router between sites: zenohd -c {out.resolve() / 'router.json5'}, "
          "see docs/multihost.md)")
    return 0


