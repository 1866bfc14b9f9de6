"""Fixtures of the deploy tests: docker-compose.yml as data and helpers to read it (no engine needed)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import types
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
COMPOSE_FILE = REPO / "docker-compose.yml"
DEPLOY = REPO / "deploy"
ROUTER_CONFIG = DEPLOY / "zenoh-router.json5"

_VAR = re.compile(r"\$\{([A-Z0-9_]+)(?::-([^}]*))?\}")


def _yaml_via_compose_interpreter(text: str) -> Any:
    """Parse YAML with the interpreter that runs docker-compose v1 (it always has PyYAML)."""
    compose = shutil.which("docker-compose")
    if compose is None:
        return None
    with open(compose, "rb") as f:
        first = f.readline().decode(errors="replace")
    if not first.startswith("#!") or "python" not in first:
        return None
    interpreter = first[2:].strip().split()
    out = subprocess.run([*interpreter, "-c", "import json, sys, yaml; json.dump(yaml.safe_load(sys.stdin), sys.stdout)"],
                         input=text, capture_output=True, text=True, timeout=60)
    return json.loads(out.stdout) if out.returncode == 0 else None


def load_yaml(path: Path) -> Any:
    """The YAML file as Python data, or skip (saying why) when no YAML loader is available."""
    text = path.read_text()
    try:
        import yaml  # type: ignore[import-untyped]
    except ImportError:
        data = _yaml_via_compose_interpreter(text)
        if data is None:
            pytest.skip("no YAML loader: PyYAML is not installed and no docker-compose v1 interpreter has it")
        return data
    return yaml.safe_load(text)


def substitute(value: str, env: dict[str, str] | None = None) -> str:
    """Compose's ``${VAR:-default}`` / ``${VAR}`` substitution with ``env`` (empty: the defaults)."""
    env = env or {}

    def repl(m: re.Match[str]) -> str:
        name, default = m.group(1), m.group(2)
        if env.get(name):
            return env[name]
        if default is None:
            raise KeyError(f"{name} has no default in {value!r}")
        return default
    return _VAR.sub(repl, value)


def service_module(service: dict[str, Any]) -> str:
    """The ``kagami.*`` module a compose service runs (``python -m MODULE ...``)."""
    cmd = service.get("command")
    if not (isinstance(cmd, list) and len(cmd) >= 3 and cmd[0] == "python" and cmd[1] == "-m"):
        raise ValueError(f"command {cmd!r} is not ['python', '-m', MODULE, ...]")
    return cmd[2]


def environment(service: dict[str, Any]) -> dict[str, str]:
    env = service.get("environment") or {}
    if isinstance(env, list):
        env = dict(item.split("=", 1) for item in env)
    return {k: str(v) for k, v in env.items()}


def router_listen_port() -> int:
    """Port of the router's listen endpoint in deploy/zenoh-router.json5."""
    import zenoh

    endpoints = json.loads(zenoh.Config.from_file(str(ROUTER_CONFIG)).get_json("listen/endpoints"))
    if isinstance(endpoints, dict):
        endpoints = endpoints["router"]
    (endpoint,) = endpoints
    return int(endpoint.rsplit(":", 1)[1])


@pytest.fixture(scope="session")
def compose_spec() -> dict[str, Any]:
    """docker-compose.yml as data (anchors and merge keys resolved, variables not substituted)."""
    return load_yaml(COMPOSE_FILE)


@pytest.fixture(scope="session")
def deploy() -> types.SimpleNamespace:
    """The helpers and paths of this conftest (test modules cannot import it by name)."""
    return types.SimpleNamespace(REPO=REPO, COMPOSE_FILE=COMPOSE_FILE, DEPLOY=DEPLOY, ROUTER_CONFIG=ROUTER_CONFIG,
                                 substitute=substitute, service_module=service_module, environment=environment,
                                 router_listen_port=router_listen_port, load_yaml=load_yaml)
