"""A real console process with its login token: the page, its assets and its WebSocket are refused
without the token or from a foreign Origin, and open with it (plain HTTP and WebSocket clients)."""

from __future__ import annotations

import http.client
import http.cookiejar
import urllib.request
from urllib.parse import urlsplit

import pytest
import viser
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from kagami.console.gate import COOKIE


def _get(url: str, path: str, headers: dict[str, str] | None = None) -> http.client.HTTPResponse:
    parts = urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=30)
    conn.request("GET", path, headers=headers or {})
    response = conn.getresponse()
    response.read()
    conn.close()
    return response


def _ws(url: str, origin: str, cookie: str = "") -> None:
    parts = urlsplit(url)
    headers = {"Cookie": cookie} if cookie else {}
    with connect(f"ws://{parts.netloc}/", origin=origin, additional_headers=headers,  # type: ignore[arg-type]
                 subprotocols=[f"viser-v{viser.__version__}"], open_timeout=30) as ws:  # type: ignore[list-item]
        assert ws.subprotocol == f"viser-v{viser.__version__}"


def test_console_requires_its_token_and_the_page_s_origin(start_console) -> None:
    proc, url = start_console("--profile", "none", "--auth", "token")
    parts = urlsplit(url)
    token = parts.query.removeprefix("token=")
    assert len(token) >= 16, f"the printed URL carries no token: {url}"
    base = f"http://{parts.netloc}"

    assert _get(base, "/").status == 401, "the page without a token"
    assert _get(base, "/?token=wrong-token-wrong-token").status == 401
    login = _get(base, f"/?token={token}")
    assert login.status == 303
    cookie = login.getheader("Set-Cookie").split(";", 1)[0]
    assert cookie == f"{COOKIE}={token}"
    assert _get(base, "/", {"Cookie": cookie}).status == 200, "the page with the cookie"

    with pytest.raises(InvalidStatus) as no_cookie:
        _ws(url, origin=base)
    assert no_cookie.value.response.status_code == 401
    with pytest.raises(InvalidStatus) as foreign:
        _ws(url, origin="http://evil.example", cookie=cookie)
    assert foreign.value.response.status_code == 403
    _ws(url, origin=base, cookie=cookie)  # the page's own origin with the cookie: viser accepts it

    # a client that keeps cookies, as a browser does, follows the login redirect to the page
    jar = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
    with jar.open(url, timeout=30) as page:
        assert page.status == 200 and b"<html" in page.read(4096).lower()

    out = proc.output()
    assert "refused (401)" in out and "refused (403)" in out, out
    assert token in out, "the token must be printed at start (like a notebook server)"


def test_console_on_loopback_without_token_still_checks_the_origin(start_console) -> None:
    _, url = start_console("--profile", "none")
    assert "token=" not in url
    base = f"http://{urlsplit(url).netloc}"
    assert _get(base, "/").status == 200
    assert _get(base, "/", {"Host": "evil.example"}).status == 403, "a DNS-rebound host name"
    with pytest.raises(InvalidStatus) as foreign:
        _ws(url, origin="http://evil.example")
    assert foreign.value.response.status_code == 403
    _ws(url, origin=base)
