"""Who may open the console: the login token and the WebSocket Origin check (pure decisions).

viser serves the page and its WebSocket from one ``websockets`` server and has no authentication;
:mod:`kagami.console.webgate` runs :func:`decide` on every HTTP request and WebSocket handshake
before viser sees it. Like a notebook server, the console prints ``http://HOST:PORT/?token=T``:
opening it sets an HttpOnly, SameSite=Strict cookie and redirects to the page; every later request
(assets, the WebSocket) must carry the cookie. A WebSocket is accepted only from the page's own
origin (or an ``--allowed-origins`` one): a page on another site (``http://evil.example``) is
refused even though the browser would send the cookie along. Without a token (loopback only) the
``Host`` must be a loopback name, so a DNS-rebound foreign name cannot reach the console either.
"""

from __future__ import annotations

import hmac
import ipaddress
from dataclasses import dataclass
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlsplit

COOKIE = "kagami_console_token"
LOOPBACK_NAMES = ("localhost",)


@dataclass(frozen=True)
class Policy:
    """``token``: required on every request when not empty; ``origins``: extra allowed Origins."""

    token: str = ""
    origins: tuple[str, ...] = ()


@dataclass(frozen=True)
class Refusal:
    """An HTTP answer instead of viser's: status, headers, body."""

    status: int
    reason: str
    headers: tuple[tuple[str, str], ...] = ()
    body: bytes = b""


def is_loopback(host: str) -> bool:
    """True for ``localhost``, ``127.x.x.x`` and ``::1`` (a host part without the port)."""
    host = host.strip("[]").lower()
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def host_name(host_header: str) -> str:
    """The name part of a ``Host`` header (``[::1]:8080`` -> ``::1``)."""
    return (urlsplit(f"//{host_header}").hostname or "") if host_header else ""


def _token_ok(policy: Policy, given: str) -> bool:
    return bool(given) and hmac.compare_digest(given.encode(), policy.token.encode())


def _cookie_token(cookie_header: str) -> str:
    jar: SimpleCookie = SimpleCookie()
    try:
        jar.load(cookie_header or "")
    except Exception:  # noqa: BLE001 - a malformed cookie header is no token
        return ""
    morsel = jar.get(COOKIE)
    return morsel.value if morsel else ""


def origin_allowed(policy: Policy, origin: str, host_header: str) -> bool:
    """The page's own origin (same host and port as the request) or one listed in the policy."""
    if origin in policy.origins:
        return True
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and bool(parts.netloc) and parts.netloc.lower() == host_header.lower()


LOGIN_PAGE = """<!doctype html><html><head><title>Kagami console: log in</title></head>
<body style="font-family:sans-serif;max-width:40em;margin:4em auto">
<h2>Kagami console</h2><p>This console needs its login token. Open the URL the console printed at start
(<code>http://HOST:PORT/?token=...</code>) or paste the token:</p>
<form method="get" action="/"><input name="token" type="password" size="40" autofocus>
<button type="submit">Log in</button></form></body></html>""".encode()


def decide(policy: Policy, path: str, headers: dict[str, str], websocket: bool) -> Refusal | None:
    """None to let viser answer; otherwise the refusal (or the login redirect) to send.

    ``headers``: request headers with lower-case names.
    """
    host = headers.get("host", "")
    if not policy.token and not is_loopback(host_name(host)):
        return Refusal(403, "Forbidden", body=b"this console without a token answers only to a loopback host name\n")
    if websocket:
        origin = headers.get("origin", "")
        if origin and not origin_allowed(policy, origin, host):
            return Refusal(403, "Forbidden", body=f"origin {origin} may not open this console\n".encode())
        if policy.token and not _token_ok(policy, _cookie_token(headers.get("cookie", ""))):
            return Refusal(401, "Unauthorized", body=b"log in first (open the console's URL with ?token=...)\n")
        return None
    if not policy.token:
        return None
    query = parse_qs(urlsplit(path).query).get("token", [""])[0]
    if query:
        if not _token_ok(policy, query):
            return Refusal(401, "Unauthorized", (("Content-Type", "text/html; charset=utf-8"),), LOGIN_PAGE)
        cookie = f"{COOKIE}={policy.token}; Path=/; HttpOnly; SameSite=Strict"
        return Refusal(303, "See Other", (("Location", urlsplit(path).path or "/"), ("Set-Cookie", cookie)))
    if _token_ok(policy, _cookie_token(headers.get("cookie", ""))):
        return None
    return Refusal(401, "Unauthorized", (("Content-Type", "text/html; charset=utf-8"),), LOGIN_PAGE)
