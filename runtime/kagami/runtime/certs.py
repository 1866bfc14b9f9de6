"""``kagami certs DIR``: a local CA, a certificate and a password for every principal, and the
router's user dictionary (the layout of :mod:`kagami.runtime.credentials`).

Every principal's certificate has its name as common name (the router's access control matches it
with mutual TLS) and is signed by the CA; the router's also names the hosts clients reach it by
(``router``, ``localhost``, ``127.0.0.1`` and every ``--host``). Keys are ECDSA P-256; private keys
and passwords are readable by their owner and group only (0640: containers read them through the
group of whoever ran the command, ``group_add`` in docker-compose.yml). Existing files are kept (a second run adds what is
missing, and the router's certificate again when ``--host`` is given; ``--force`` remakes everything).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import secrets
from collections.abc import Iterable
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from kagami.protocol.keys import PRINCIPALS

from .credentials import CA_CERT, CA_KEY, CERT, DICTIONARY, KEY, PASSWORD

ROUTER_HOSTS = ("router", "localhost", "127.0.0.1")
"""Names on the router's certificate besides ``--host`` ones (the compose service name, loopback)."""

VALID_DAYS = 825


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Kagami"), x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write(path: Path, data: bytes, private: bool) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o640 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _san(hosts: Iterable[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for h in dict.fromkeys(hosts):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def make_ca(directory: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    """A new self-signed CA, written to ``ca.pem`` / ``ca.key``."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(_name("Kagami local CA")).issuer_name(_name("Kagami local CA"))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=VALID_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    _write(directory / CA_CERT, cert.public_bytes(serialization.Encoding.PEM), private=False)
    _write(directory / CA_KEY, _key_pem(key), private=True)
    return cert, key


def load_ca(directory: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    cert = x509.load_pem_x509_certificate((directory / CA_CERT).read_bytes())
    key = serialization.load_pem_private_key((directory / CA_KEY).read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise ValueError(f"{directory / CA_KEY} is not an EC key made by `kagami certs`")
    return cert, key


def issue(ca: tuple[x509.Certificate, ec.EllipticCurvePrivateKey], cn: str, hosts: Iterable[str]) -> tuple[bytes, bytes]:
    """A certificate (PEM) for common name ``cn`` valid for ``hosts``, and its private key (PEM)."""
    ca_cert, ca_key = ca
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=VALID_DAYS))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(_san([cn, *hosts]), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    return cert.public_bytes(serialization.Encoding.PEM), _key_pem(key)


def make_credentials(directory: Path, router_hosts: tuple[str, ...] = (), force: bool = False) -> list[Path]:
    """Write the whole credentials directory; returns the files written (existing ones are kept
    unless ``force``). The router's dictionary is rewritten from every principal's password."""
    directory.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if force or not (directory / CA_CERT).is_file() or not (directory / CA_KEY).is_file():
        ca = make_ca(directory)
        written += [directory / CA_CERT, directory / CA_KEY]
        force = True  # a new CA invalidates every certificate
    else:
        ca = load_ca(directory)
    lines = []
    for p in PRINCIPALS:
        folder = directory / p.name
        pw = folder / PASSWORD
        if force or not pw.is_file():
            _write(pw, (secrets.token_urlsafe(24) + "\n").encode(), private=True)
            written.append(pw)
        lines.append(f"{p.name}:{pw.read_text().strip()}")
        reissue = p.name == "router" and bool(router_hosts)  # new --host names
        if force or reissue or not (folder / CERT).is_file() or not (folder / KEY).is_file():
            hosts = (*ROUTER_HOSTS, *router_hosts) if p.name == "router" else ()
            cert, key = issue(ca, p.name, hosts)
            _write(folder / CERT, cert, private=False)
            _write(folder / KEY, key, private=True)
            written += [folder / CERT, folder / KEY]
    _write(directory / "router" / DICTIONARY, ("\n".join(lines) + "\n").encode(), private=True)
    written.append(directory / "router" / DICTIONARY)
    return written
