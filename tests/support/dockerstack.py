"""Test harness for the docker compose stack: find a Docker engine (or skip, saying why), build the
local base image when needed, and run one compose project of a test's own (its own project name,
image tag and free loopback host ports), always taken down.

Used by ``tests/deploy/test_compose_stack.py`` (the stack comes up) and
``tests/e2e/test_experiment_teleop.py`` (the paper's experiment 1 against the stack).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
import uuid
from collections.abc import Sequence
from pathlib import Path

from kagami.runtime import ZenohConfig
from kagami.runtime.certs import make_credentials
from kagami.runtime.session import open_session

from .harness import free_port

LOCAL_BASE = "kagami-base:bookworm"
TEST_IMAGE = "kagami:test"
"""The image tag every stack test builds and reuses (Docker's layer cache makes a rebuild cheap)."""


def run(cmd: list[str], timeout: float, env: dict[str, str] | None = None, check: bool = True,
        cwd: str | None = None) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)
    if check and out.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {out.returncode}:\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}")
    return out


def require_engine() -> None:
    """Skip the calling test, saying why, unless a Docker engine answers."""
    import pytest

    if shutil.which("docker") is None:
        pytest.skip("no Docker engine: the docker command is not installed")
    try:
        info = subprocess.run(["docker", "info"], capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.skip("no Docker engine: `docker info` did not answer within 60 s")
    if info.returncode != 0:
        pytest.skip(f"no Docker engine: `docker info` failed: {info.stderr.strip()[-300:]}")


def compose_command() -> list[str]:
    """``docker compose`` or ``docker-compose``; skips the calling test when neither is installed."""
    import pytest

    if subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=60).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    pytest.skip("a Docker engine is here but neither `docker compose` nor `docker-compose` is installed")


def image_exists(name: str) -> bool:
    return subprocess.run(["docker", "image", "inspect", name], capture_output=True, timeout=60).returncode == 0


def base_image(repo: Path) -> str:
    """KAGAMI_BASE_IMAGE when set; else the local debootstrapped base, built when missing."""
    base = os.environ.get("KAGAMI_BASE_IMAGE", "")
    if base and not base.startswith("kagami-base:"):
        return base
    base = base or LOCAL_BASE
    if not image_exists(base):
        run(["bash", str(repo / "deploy" / "base" / "build-base.sh")], timeout=1500,
            env={**os.environ, "KAGAMI_BASE_IMAGE": base})
    return base


class Stack:
    """One compose project of a test; ``down()`` removes its containers and network.

    ``files``: compose files after ``docker-compose.yml`` (overrides: mounts, service options).
    """

    def __init__(self, compose: list[str], repo: Path, base: str, files: Sequence[Path] = (),
                 image: str = TEST_IMAGE) -> None:
        self.project = f"kagamitest{uuid.uuid4().hex[:8]}"
        self.router_port = free_port()
        self.console_port = free_port()
        self.compose = [*compose, "-f", str(repo / "docker-compose.yml"),
                        *(a for f in files for a in ("-f", str(f))), "-p", self.project]
        self.cwd = str(repo)
        self.image = image
        self.timings: dict[str, float] = {}
        # the stack's credentials (authentication, ACL and mutual TLS are on by default), made for
        # this project only; the containers read them through the group of this process
        self._credentials = tempfile.TemporaryDirectory(prefix="kagami-credentials-")
        self.credentials = self._credentials.name
        make_credentials(Path(self.credentials))
        os.chmod(self.credentials, 0o750)
        self.console_token = f"test-{uuid.uuid4().hex}"
        self.env = {**os.environ, "KAGAMI_CREDENTIALS_DIR": self.credentials,
                    "KAGAMI_CREDENTIALS_GID": str(os.getgid()), "KAGAMI_CONSOLE_TOKEN": self.console_token, "KAGAMI_BASE_IMAGE": base, "KAGAMI_IMAGE": image, "KAGAMI_BIND": "127.0.0.1",
                    "KAGAMI_ROUTER_HOST_PORT": str(self.router_port),
                    "KAGAMI_CONSOLE_HOST_PORT": str(self.console_port), "KAGAMI_ROBOT": "talos"}

    @property
    def router(self) -> str:
        """The router's endpoint as seen from this host (mutual TLS; the router's certificate names 127.0.0.1)."""
        return f"tls/127.0.0.1:{self.router_port}"

    def zenoh(self, user: str = "operator") -> ZenohConfig:
        """A client config that logs in to this stack's router as ``user``."""
        return ZenohConfig(mode="client", connect=(self.router,), credentials=self.credentials, user=user)

    def run(self, *args: str, timeout: float = 600, check: bool = True) -> subprocess.CompletedProcess[str]:
        return run([*self.compose, *args], timeout, env=self.env, check=check, cwd=self.cwd)

    def containers(self) -> dict[str, dict]:
        """docker inspect of this project's containers, by compose service name."""
        ids = run(["docker", "ps", "-aq", "--filter", f"label=com.docker.compose.project={self.project}"], 60)
        ids_list = ids.stdout.split()
        if not ids_list:
            return {}
        data = json.loads(run(["docker", "inspect", *ids_list], 60).stdout)
        return {c["Config"]["Labels"]["com.docker.compose.service"]: c for c in data}

    def wait_router(self, timeout: float = 180) -> None:
        """Until a Zenoh client session to the router's published port opens."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                open_session(self.zenoh()).close()
                return
            except RuntimeError:
                if time.monotonic() > deadline:
                    raise AssertionError(f"the router never accepted a client on {self.router}\n"
                                         f"{self.diagnostics()}") from None
                time.sleep(1)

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
        self._credentials.cleanup()
