"""The whole stack in Docker: build the images, `compose up`, every implemented service's
liveliness token seen THROUGH THE ROUTER from this host, every container healthy, the console's
page served, then `compose down` (always). Skips, saying why, without a Docker engine.

Runs under its own compose project name, image tag and free loopback host ports, so it never
touches another stack. Which services are implemented is decided at run time inside the image:
one that exits with code 3 ("not implemented yet") is not waited for.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
import urllib.request
import uuid
from collections.abc import Iterator

import pytest
import zenoh

from kagami.protocol import alive_prefix
from kagami.runtime.config import ZenohConfig
from kagami.runtime.harness import free_port
from kagami.runtime.session import open_session

pytestmark = [pytest.mark.slow, pytest.mark.timeout(3000)]

LOCAL_BASE = "kagami-base:bookworm"
IMAGE = "kagami:test"
NOT_IMPLEMENTED = 3

# Run inside the image: exit code of each service started as a client of a router that is not
# there. An implemented service fails to connect (1); an unimplemented one exits 3 before that.
PROBE = """
import json, subprocess, sys
codes = {}
for module in sys.argv[1:]:
    try:
        codes[module] = subprocess.run([sys.executable, "-m", module, "--mode", "client", "--connect",
                                        "tcp/127.0.0.1:9"], capture_output=True, timeout=120).returncode
    except subprocess.TimeoutExpired:
        codes[module] = -1
print(json.dumps(codes))
"""


def _run(cmd: list[str], timeout: float, env: dict[str, str] | None = None, check: bool = True,
         cwd: str | None = None) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)
    if check and out.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {out.returncode}:\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}")
    return out


def _engine() -> None:
    """Skip, saying why, unless a Docker engine answers."""
    if shutil.which("docker") is None:
        pytest.skip("no Docker engine: the docker command is not installed")
    try:
        info = subprocess.run(["docker", "info"], capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.skip("no Docker engine: `docker info` did not answer within 60 s")
    if info.returncode != 0:
        pytest.skip(f"no Docker engine: `docker info` failed: {info.stderr.strip()[-300:]}")


def _compose_command() -> list[str]:
    if subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=60).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    pytest.skip("a Docker engine is here but neither `docker compose` nor `docker-compose` is installed")


def _image_exists(name: str) -> bool:
    return subprocess.run(["docker", "image", "inspect", name], capture_output=True, timeout=60).returncode == 0


def _base_image(repo) -> str:  # noqa: ANN001 - a Path
    """KAGAMI_BASE_IMAGE when set; else the local debootstrapped base, built when missing."""
    base = os.environ.get("KAGAMI_BASE_IMAGE", "")
    if base and not base.startswith("kagami-base:"):
        return base
    base = base or LOCAL_BASE
    if not _image_exists(base):
        _run(["bash", str(repo / "deploy" / "base" / "build-base.sh")], timeout=1500,
             env={**os.environ, "KAGAMI_BASE_IMAGE": base})
    return base


class Stack:
    """One compose project of this test; ``down()`` removes its containers and network."""

    def __init__(self, compose: list[str], repo, base: str) -> None:  # noqa: ANN001
        self.project = f"kagamitest{uuid.uuid4().hex[:8]}"
        self.router_port = free_port()
        self.console_port = free_port()
        self.compose = [*compose, "-f", str(repo / "docker-compose.yml"), "-p", self.project]
        self.cwd = str(repo)
        self.env = {**os.environ, "KAGAMI_BASE_IMAGE": base, "KAGAMI_IMAGE": IMAGE, "KAGAMI_BIND": "127.0.0.1",
                    "KAGAMI_ROUTER_HOST_PORT": str(self.router_port),
                    "KAGAMI_CONSOLE_HOST_PORT": str(self.console_port), "KAGAMI_ROBOT": "talos"}

    def run(self, *args: str, timeout: float = 600, check: bool = True) -> subprocess.CompletedProcess[str]:
        return _run([*self.compose, *args], timeout, env=self.env, check=check, cwd=self.cwd)

    def containers(self) -> dict[str, dict]:
        """docker inspect of this project's containers, by compose service name."""
        ids = _run(["docker", "ps", "-aq", "--filter", f"label=com.docker.compose.project={self.project}"], 60)
        ids_list = ids.stdout.split()
        if not ids_list:
            return {}
        data = json.loads(_run(["docker", "inspect", *ids_list], 60).stdout)
        return {c["Config"]["Labels"]["com.docker.compose.service"]: c for c in data}

    def diagnostics(self) -> str:
        ps = self.run("ps", check=False, timeout=120)
        logs = self.run("logs", "--no-color", "--tail", "30", check=False, timeout=120)
        return f"compose ps:\n{ps.stdout}\ncompose logs:\n{logs.stdout[-12000:]}"

    def down(self) -> None:
        self.run("down", "--volumes", "--remove-orphans", "--timeout", "15", check=False, timeout=600)
        left = self.containers()
        for c in left.values():  # a container compose could not stop
            subprocess.run(["docker", "rm", "-f", c["Id"]], capture_output=True, timeout=120)
        subprocess.run(["docker", "network", "rm", f"{self.project}_default"], capture_output=True, timeout=120)


@pytest.fixture
def stack(deploy) -> Iterator[Stack]:
    _engine()
    compose = _compose_command()
    t0 = time.monotonic()
    base = _base_image(deploy.REPO)
    s = Stack(compose, deploy.REPO, base)
    s.timings = {"base_s": time.monotonic() - t0}  # type: ignore[attr-defined]
    try:
        yield s
    finally:
        t = time.monotonic()
        s.down()
        s.timings["down_s"] = time.monotonic() - t  # type: ignore[attr-defined]
        print("deploy stack timings:", {k: round(v, 1) for k, v in s.timings.items()})  # type: ignore[attr-defined]


def _implemented(image: str, modules: dict[str, str]) -> dict[str, int]:
    """Exit code of every service module when run inside the image with no router to join."""
    out = _run(["docker", "run", "--rm", "--network", "none", image, "python", "-c", PROBE, *modules.values()], 600)
    codes = json.loads(out.stdout.strip().splitlines()[-1])
    return {name: codes[module] for name, module in modules.items()}


def test_stack_comes_up_and_every_service_is_alive_through_the_router(stack: Stack, compose_spec, deploy) -> None:
    timings = stack.timings  # type: ignore[attr-defined]
    services = {name: deploy.service_module(s) for name, s in compose_spec["services"].items() if name != "router"}

    t = time.monotonic()
    stack.run("build", "router", timeout=2400)  # one image for all: building one service builds it
    timings["build_s"] = time.monotonic() - t

    t = time.monotonic()
    codes = _implemented(IMAGE, services)
    timings["probe_s"] = time.monotonic() - t
    expected = sorted(name for name, code in codes.items() if code != NOT_IMPLEMENTED)
    print("service exit codes with no router (3 = not implemented yet):", codes)
    assert expected, f"no service is implemented yet: {codes}"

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
    endpoint = f"tcp/127.0.0.1:{stack.router_port}"
    session = None
    deadline = time.monotonic() + 180
    while session is None:
        try:
            session = open_session(ZenohConfig(mode="client", connect=(endpoint,)))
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
                    "--mode", "client", "--connect", endpoint], 180)
        status = json.loads(out.stdout)
        print("kagami status through the router:", {n: (s["state"], s["rates_out"]) for n, s in status.items()})
        for name in expected:
            assert status.get(name, {}).get("alive"), f"kagami status does not list {name}: {status}"
            assert status[name]["state"] != "unknown", f"no ServiceHealth from {name} through the router: {status}"

        if "console" in expected:
            with urllib.request.urlopen(f"http://127.0.0.1:{stack.console_port}/", timeout=30) as page:
                assert page.status == 200
                assert b"<html" in page.read(4096).lower()

        sub.undeclare()
    finally:
        session.close()
