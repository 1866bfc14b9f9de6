"""The access-control list generated from the key table: consistent with the services' code, default
deny, each principal's rules only its own; credentials and `kagami certs` (real files, real X.509)."""

from __future__ import annotations

import re
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.x509.oid import NameOID

from kagami.protocol.keys import PRINCIPALS, TOPICS, principal
from kagami.runtime.access import access_control, publishes, reads, tokens
from kagami.runtime.certs import make_credentials
from kagami.runtime.credentials import client_entries, resolve, router_entries
from kagami.runtime.registry import SERVICES

REPO = Path(__file__).resolve().parents[2]
CALL = re.compile(r'node\.(publisher|subscribe)\(\s*"([^"]+)"')


def test_every_service_is_a_principal_and_every_named_principal_exists() -> None:
    names = {p.name for p in PRINCIPALS}
    assert {s.name for s in SERVICES} <= names
    for t in TOPICS:
        assert set(t.pub) <= names and set(t.sub) <= names, t.suffix
        assert t.pub or t.suffix == "health/*", f"{t.suffix}: nobody may publish it"


@pytest.mark.parametrize("service", [s.name for s in SERVICES])
def test_what_each_service_publishes_and_reads_is_allowed_by_the_table(service: str) -> None:
    """Every ``node.publisher("KEY")`` / ``node.subscribe("KEY")`` in a service's service.py is in
    the key table's ``pub`` / readers of that service: the ACL never blocks the stack itself."""
    folder = REPO / ("console" if service == "console" else f"services/{service}") / "kagami" / service
    calls = CALL.findall((folder / "service.py").read_text())
    assert calls, f"no node.publisher/subscribe call found in {folder / 'service.py'}"
    by_suffix = {t.suffix: t for t in TOPICS}
    for kind, suffix in calls:
        t = by_suffix.get(suffix) or by_suffix["health/*"]
        allowed = t.pub if kind == "publisher" else t.readers
        assert service in allowed, f"{service} calls node.{kind}({suffix!r}) but the key table does not allow it"


def test_acl_is_default_deny_with_one_policy_per_principal() -> None:
    acl = access_control(tls=True)
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    rule_ids = {r["id"] for r in acl["rules"]}
    assert len(rule_ids) == len(acl["rules"])
    assert all(r["permission"] == "allow" for r in acl["rules"])
    for p in PRINCIPALS:
        (policy,) = [x for x in acl["policies"] if x["subjects"] == [p.name]]
        assert set(policy["rules"]) <= rule_ids and all(r.startswith(f"{p.name}-") for r in policy["rules"])
        (subject,) = [s for s in acl["subjects"] if s["id"] == p.name]
        assert subject == {"id": p.name, "usernames": [p.name], "cert_common_names": [p.name]}
    assert "cert_common_names" not in access_control(tls=False)["subjects"][0]


def test_robot_and_servo_commands_have_only_their_owners() -> None:
    owners = {p.name for p in PRINCIPALS if "kagami/*/robot/command" in publishes(p)}
    assert owners == {"servo"}
    assert {p.name for p in PRINCIPALS if "kagami/*/servo/command" in publishes(p)} == {"speech", "console", "operator"}
    assert publishes(principal("sim")) == ["kagami/*/robot/state", "kagami/*/robot/imu", "kagami/*/sim/contacts",
                                          "kagami/*/health/sim"]
    assert "kagami/*/robot/command" in reads(principal("sim"))
    assert "kagami/*/robot/command" not in reads(principal("console"))
    assert reads(principal("operator")) == ["kagami/**"]
    assert tokens(principal("recorder")) == ["kagami/*/@alive/recorder", "kagami/*/@alive/replay"]


def test_kagami_certs_makes_a_ca_signed_certificate_and_a_password_per_principal(tmp_path: Path) -> None:
    written = make_credentials(tmp_path, ("10.0.0.5", "robot-host"))
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    for p in PRINCIPALS:
        cert = x509.load_pem_x509_certificate((tmp_path / p.name / "cert.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == p.name
        cert.verify_directly_issued_by(ca)
        for secret in ("key.pem", "password"):
            mode = stat.S_IMODE((tmp_path / p.name / secret).stat().st_mode)
            assert mode & 0o007 == 0, f"{p.name}/{secret} is readable by others ({oct(mode)})"
    router = x509.load_pem_x509_certificate((tmp_path / "router" / "cert.pem").read_bytes())
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {"router", "localhost", "robot-host"} <= set(san.get_values_for_type(x509.DNSName))
    assert {str(ip) for ip in san.get_values_for_type(x509.IPAddress)} >= {"127.0.0.1", "10.0.0.5"}
    lines = (tmp_path / "router" / "passwords").read_text().split()
    assert sorted(line.split(":")[0] for line in lines) == sorted(p.name for p in PRINCIPALS)
    assert tmp_path / "ca.key" in written
    # a second run keeps every password and certificate (adds only what is missing)
    before = (tmp_path / "servo" / "password").read_text()
    assert tmp_path / "servo" / "password" not in make_credentials(tmp_path)
    assert (tmp_path / "servo" / "password").read_text() == before


def test_credentials_resolve_and_become_zenoh_entries(tmp_path: Path) -> None:
    assert resolve("servo") is None, "no credentials: an open network"
    with pytest.raises(ValueError, match="cannot read the password file"):
        resolve("servo", directory=str(tmp_path))
    make_credentials(tmp_path)
    creds = resolve("servo", directory=str(tmp_path))
    assert creds is not None and creds.tls and creds.password == (tmp_path / "servo" / "password").read_text().strip()
    entries = client_entries(creds)
    assert entries["transport/auth/usrpwd/user"] == "servo"
    assert entries["transport/link/tls/enable_mtls"] is True
    assert entries["transport/link/tls/connect_certificate"] == str(tmp_path / "servo" / "cert.pem")
    pw = tmp_path / "pw"
    pw.write_text("from-a-file\n")
    assert resolve("servo", password_file=str(pw), directory=str(tmp_path)).password == "from-a-file"
    assert resolve("servo", password="explicit", password_file=str(pw)).password == "explicit"
    assert not resolve("servo", password="explicit").tls
    assert router_entries(str(tmp_path))["transport/auth/usrpwd/dictionary_file"] == str(tmp_path / "router" / "passwords")
