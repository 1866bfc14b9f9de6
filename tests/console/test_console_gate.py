"""The console's login gate, Origin check and control desk as pure logic."""

from __future__ import annotations

import pytest

from kagami.console.control import ControlDesk
from kagami.console.gate import COOKIE, Policy, decide, is_loopback, origin_allowed
from kagami.console.service import ConsoleConfig, login_policy

TOKEN = "s3cret-token-0123456789"
LOCAL = {"host": "127.0.0.1:8080"}


def test_loopback_names() -> None:
    assert all(is_loopback(h) for h in ("localhost", "127.0.0.1", "127.3.2.1", "::1", "[::1]"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "10.0.0.5", "evil.example", "", "localhost.evil.example"))


def test_token_in_the_url_sets_a_strict_cookie_and_redirects_to_the_page() -> None:
    r = decide(Policy(token=TOKEN), f"/?token={TOKEN}", {"host": "10.0.0.5:8080"}, websocket=False)
    assert r is not None and r.status == 303
    headers = dict(r.headers)
    assert headers["Location"] == "/"
    assert headers["Set-Cookie"].startswith(f"{COOKIE}={TOKEN};") and "HttpOnly" in headers["Set-Cookie"]
    assert "SameSite=Strict" in headers["Set-Cookie"]


@pytest.mark.parametrize("path,cookie", [("/", ""), ("/?token=wrong", ""), ("/index.html", f"{COOKIE}=wrong"),
                                         ("/assets/x.js", "other=1")])
def test_pages_without_the_token_get_the_login_page(path: str, cookie: str) -> None:
    r = decide(Policy(token=TOKEN), path, {"host": "10.0.0.5:8080", "cookie": cookie}, websocket=False)
    assert r is not None and r.status == 401 and b"login token" in r.body


def test_pages_and_websocket_with_the_cookie_pass() -> None:
    headers = {"host": "10.0.0.5:8080", "cookie": f"a=b; {COOKIE}={TOKEN}"}
    assert decide(Policy(token=TOKEN), "/assets/index.js", headers, websocket=False) is None
    assert decide(Policy(token=TOKEN), "/", {**headers, "origin": "http://10.0.0.5:8080"}, websocket=True) is None


def test_websocket_needs_the_cookie_and_the_page_s_own_origin() -> None:
    p = Policy(token=TOKEN)
    host = {"host": "10.0.0.5:8080"}
    assert decide(p, "/", {**host, "origin": "http://10.0.0.5:8080"}, websocket=True).status == 401
    foreign = decide(p, "/", {**host, "origin": "http://evil.example", "cookie": f"{COOKIE}={TOKEN}"}, websocket=True)
    assert foreign is not None and foreign.status == 403
    other_port = decide(p, "/", {**host, "origin": "http://10.0.0.5:9999", "cookie": f"{COOKIE}={TOKEN}"},
                        websocket=True)
    assert other_port is not None and other_port.status == 403
    listed = Policy(token=TOKEN, origins=("https://ops.example:443",))
    assert decide(listed, "/", {**host, "origin": "https://ops.example:443", "cookie": f"{COOKIE}={TOKEN}"},
                  websocket=True) is None


def test_without_a_token_only_loopback_hosts_and_own_origins() -> None:
    open_ = Policy()
    assert decide(open_, "/", LOCAL, websocket=False) is None
    assert decide(open_, "/", {**LOCAL, "origin": "http://127.0.0.1:8080"}, websocket=True) is None
    assert decide(open_, "/", {**LOCAL, "origin": "http://evil.example"}, websocket=True).status == 403
    rebound = decide(open_, "/", {"host": "evil.example:8080", "origin": "http://evil.example:8080"}, websocket=True)
    assert rebound is not None and rebound.status == 403, "a DNS-rebound name must not reach a token-less console"


def test_origin_allowed_is_exact() -> None:
    assert origin_allowed(Policy(), "http://127.0.0.1:8080", "127.0.0.1:8080")
    assert not origin_allowed(Policy(), "http://127.0.0.1:8080.evil.example", "127.0.0.1:8080")
    assert not origin_allowed(Policy(), "null", "127.0.0.1:8080")


def test_login_policy_requires_a_token_off_loopback() -> None:
    assert login_policy(ConsoleConfig()).token == ""
    assert len(login_policy(ConsoleConfig(host="0.0.0.0")).token) >= 16
    assert login_policy(ConsoleConfig(host="0.0.0.0", token=TOKEN)).token == TOKEN
    assert login_policy(ConsoleConfig(token=TOKEN)).token == TOKEN, "a given token is always required"
    assert login_policy(ConsoleConfig(auth="token")).token
    with pytest.raises(ValueError, match="loopback"):
        login_policy(ConsoleConfig(host="0.0.0.0", auth="none"))
    with pytest.raises(ValueError, match="16 to 200"):
        login_policy(ConsoleConfig(token="short"))


def test_one_operator_in_control_and_the_estop_for_everyone() -> None:
    desk = ControlDesk()
    assert "nobody is in control" in desk.refusal(1, "servo resume")
    assert desk.refusal(1, "servo estop") is None and desk.refusal(None, "servo stop") is None
    assert desk.take(1, "alice", "10.0.0.7", 0.0) == "alice (browser 1, 10.0.0.7) took control"
    assert desk.refusal(1, "servo resume") is None
    assert "alice (browser 1, 10.0.0.7) is in control" in desk.refusal(2, "servo reset")
    assert desk.refusal(2, "servo estop") is None, "a watcher may always e-stop"
    assert desk.name_of(1) == "alice" and desk.name_of(2) == "-"
    assert desk.take(2, "  bob \n", "10.0.0.8", 1.0) == \
        "bob (browser 2, 10.0.0.8) took control from alice (browser 1, 10.0.0.7)"
    assert desk.refusal(1, "say") is not None and desk.refusal(2, "say") is None
    assert desk.release(1) is None, "only the holder can release"
    assert desk.release(2, "disconnected") == "bob (browser 2, 10.0.0.8) disconnected"
    assert desk.seat is None and desk.refusal(2, "say") is not None
    assert desk.take(3, "", "?", 2.0).startswith("browser 3 (browser 3, ?)")
