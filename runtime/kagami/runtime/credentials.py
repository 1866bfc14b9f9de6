"""Where a process finds its Zenoh credentials, and the Zenoh config entries they become.

A credentials directory (made by ``kagami certs DIR``) holds::

    DIR/ca.pem                 the local CA certificate (every party verifies the others with it)
    DIR/ca.key                 the CA's private key (only ``kagami certs`` needs it: keep it offline)
    DIR/<principal>/password   the principal's Zenoh password
    DIR/<principal>/cert.pem   its TLS certificate (common name = the principal's name)
    DIR/<principal>/key.pem    its TLS private key
    DIR/router/passwords       the router's user/password dictionary (``user:password`` lines)

A process uses only ``ca.pem`` and its own principal's folder: mount just those into a container.
The password can also come from ``--password-file`` or ``KAGAMI_PASSWORD`` (never from the image).
Pure: paths and values only; :mod:`kagami.runtime.session` and the router insert them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

CA_CERT = "ca.pem"
CA_KEY = "ca.key"
CERT = "cert.pem"
KEY = "key.pem"
PASSWORD = "password"
DICTIONARY = "passwords"
"""File names inside a credentials directory (see the module docstring)."""


@dataclass(frozen=True)
class Credentials:
    """One principal's password and, when its directory has them, its TLS files."""

    user: str
    password: str
    ca: Path | None = None
    cert: Path | None = None
    key: Path | None = None

    @property
    def tls(self) -> bool:
        return self.ca is not None and self.cert is not None and self.key is not None


def read_secret(path: Path) -> str:
    """A password file's first line; ValueError when the file is missing or empty."""
    try:
        text = path.read_text().strip()
    except OSError as exc:
        raise ValueError(f"cannot read the password file {path}: {exc.strerror}") from None
    if not text:
        raise ValueError(f"the password file {path} is empty")
    return text.splitlines()[0]


def resolve(user: str, *, password: str = "", password_file: str = "", directory: str = "") -> Credentials | None:
    """The credentials of ``user``: an explicit password wins over a password file, which wins over
    ``<directory>/<user>/password``; TLS files come from ``directory``. None when nothing is given
    (an open network). ValueError when a named file is missing."""
    folder = Path(directory) / user if directory else None
    if not password and password_file:
        password = read_secret(Path(password_file))
    if not password and folder is not None:
        password = read_secret(folder / PASSWORD)
    if not password:
        return None
    ca = cert = key = None
    if directory and (Path(directory) / CA_CERT).is_file():
        ca, cert, key = Path(directory) / CA_CERT, folder / CERT, folder / KEY  # type: ignore[operator]
        for path in (cert, key):
            if not path.is_file():
                raise ValueError(f"{directory} has a CA but no {path.name} for {user!r} ({path})")
    return Credentials(user=user, password=password, ca=ca, cert=cert, key=key)


def client_entries(creds: Credentials) -> dict[str, object]:
    """Zenoh config entries (path -> value) of a client or peer that authenticates with ``creds``:
    user/password, and with TLS the CA and its own certificate for mutual TLS."""
    out: dict[str, object] = {"transport/auth/usrpwd/user": creds.user,
                              "transport/auth/usrpwd/password": creds.password}
    if creds.tls:
        out.update({"transport/link/tls/root_ca_certificate": str(creds.ca),
                    "transport/link/tls/connect_certificate": str(creds.cert),
                    "transport/link/tls/connect_private_key": str(creds.key),
                    "transport/link/tls/listen_certificate": str(creds.cert),
                    "transport/link/tls/listen_private_key": str(creds.key),
                    "transport/link/tls/enable_mtls": True})
    return out


def router_entries(directory: str) -> dict[str, object]:
    """Zenoh config entries of the router: its own credentials, the user dictionary every client is
    checked against, and (when the directory has a CA) its TLS listen certificate with mutual TLS."""
    creds = resolve("router", directory=directory)
    if creds is None:  # resolve raises on a missing file; an empty directory argument is the caller's bug
        raise ValueError("the router needs a credentials directory")
    dictionary = Path(directory) / "router" / DICTIONARY
    if not dictionary.is_file():
        raise ValueError(f"no user dictionary {dictionary} (make one with `kagami certs {directory}`)")
    out = client_entries(creds)
    out["transport/auth/usrpwd/dictionary_file"] = str(dictionary)
    return out
