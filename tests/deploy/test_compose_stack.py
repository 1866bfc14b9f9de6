"""The whole stack in Docker: build the images, `compose up`, every service's liveliness token
seen THROUGH THE ROUTER from this host, every container healthy, the console's page served, then
`compose down` (always). Skips, saying why, without a Docker engine.

Runs under its own compose project name, image tag and free loopback host ports, so it never
touches another stack.
"""

from __future__ import annotations

import json
import sys
import threading
import time
import http.cookiejar
import urllib.error
import urllib.request
from collections.abc import Iterator

import pytest
import zenoh

from kagami.protocol import alive_prefix
from kagami.runtime.config import ZenohConfig
from kagami.runtime.session import open_session
from support.dockerstack import TEST_IMAGE, Stack, base_image, compose_command, require_engine
from support.dockerstack import run as _run

pytestmark = [pytest.mark.slow, pytest.mark.timeout(3000)]

IMAGE = TEST_IMAGE


@pytest.fixture
def stack(deploy) -> Iterator[Stack]:
    require_engine()
    compose = compose_command()
    t0 = time.monotonic()
    base = base_image(deploy.REPO)
    s = Stack(compose, deploy.REPO, base, image=IMAGE)
    s.timings = {"base_s": time.monotonic() - t0}
    try:
        yield s
    finally:
        t = time.monotonic()
        s.down()
        s.timings["down_s"] = time.monotonic() - t
        print("deploy stack timings:", {k: round(v, 1) for k, v in s.timings.items()})


def test_stack_comes_up_and_every_service_is_alive_through_the_router(stack: Stack, compose_spec, deploy) -> None:
    timings = stack.timings
    expected = sorted(name for name in compose_spec["services"] if name != "router")

    t = time.monotonic()
    stack.run("build", "router", timeout=2400)  # one image for all: building one service builds it
    timings["build_s"] = time.monotonic() - t

    t = time.monotonic()
    stack.run("up", "-d", timeout=900)
    seen: set[str] = set()
    cond = threading.Condition()

    def on_token(sample: zenoh.Sample) -> None:
        with cond:
            service = str(sample.key_expr).rsplit("/", 1)[-1]
            (seen.add if sample.kind == zenoh.SampleKind.PUT else seen.discard)(service)
            cond.notify_all()

    # A Zenoh client on this host, joined only to the router's published loopback port.
    endpoint = stack.router
    session = None
    deadline = time.monotonic() + 180
    while session is None:
        try:
            session = open_session(stack.zenoh())
        except RuntimeError:
            if time.monotonic() > deadline:
                raise AssertionError(f"the router never accepted a client on {endpoint}\n{stack.diagnostics()}")
            time.sleep(1)
    try:
        sub = session.liveliness().declare_subscriber(alive_prefix("talos"), on_token, history=True)
        deadline = time.monotonic() + 600
        while True:
            with cond:
                if cond.wait_for(lambda: set(expected) <= seen, timeout=5):
                    break
            crashing = {name: c["RestartCount"] for name, c in stack.containers().items()
                        if name in expected and name not in seen and c["RestartCount"] >= 2}
            assert not crashing and time.monotonic() < deadline, (
                f"alive through the router: {sorted(seen)}, expected {expected}; restarting: {crashing}\n"
                f"{stack.diagnostics()}")
        timings["alive_s"] = time.monotonic() - t

        # Docker's own health checks (deploy/healthcheck.py) agree.
        t = time.monotonic()
        deadline = time.monotonic() + 300
        while True:
            health = {name: c["State"].get("Health", {}).get("Status") for name, c in stack.containers().items()}
            if all(health.get(name) == "healthy" for name in ["router", *expected]):
                break
            if time.monotonic() > deadline:
                raise AssertionError(f"containers not healthy: {health}\n{stack.diagnostics()}")
            time.sleep(3)
        timings["healthy_s"] = time.monotonic() - t

        # ServiceHealth (data, not only liveliness) crosses the router: `kagami status` on this host.
        out = _run([sys.executable, "-m", "kagami.cli", "status", "--json", "--wait", "5", "--robot", "talos",
                    "--mode", "client", "--connect", endpoint, "--credentials", stack.credentials], 180)
        status = json.loads(out.stdout)
        print("kagami status through the router:", {n: (s["state"], s["rates_out"]) for n, s in status.items()})
        for name in expected:
            assert status.get(name, {}).get("alive"), f"kagami status does not list {name}: {status}"
            assert status[name]["state"] != "unknown", f"no ServiceHealth from {name} through the router: {status}"

        # security on by default: no credentials or a wrong password is refused by the router; the
        # console answers only with its token
        with pytest.raises(RuntimeError, match="cannot open Zenoh session"):
            open_session(ZenohConfig(mode="client", connect=(endpoint,))).close()
        with pytest.raises(RuntimeError, match="cannot open Zenoh session"):
            open_session(ZenohConfig(mode="client", connect=(endpoint,), credentials=stack.credentials,
                                     user="servo", password="wrong-password")).close()
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"http://127.0.0.1:{stack.console_port}/", timeout=30)
        assert refused.value.code == 401
        browser = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
        with browser.open(f"http://127.0.0.1:{stack.console_port}/?token={stack.console_token}", timeout=30) as page:
            assert page.status == 200
            assert b"<html" in page.read(4096).lower()

        sub.undeclare()
    finally:
        session.close()
