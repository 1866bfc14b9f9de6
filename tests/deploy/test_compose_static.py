"""docker-compose.yml and deploy/ checked without a Docker engine: every service builds from an
existing Dockerfile and runs a command the project defines; ports, environment and health checks
are consistent with the services and the router config."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from kagami.protocol.keys import PRINCIPALS
from kagami.runtime.config import CommonConfig, env_names
from kagami.runtime.registry import SERVICES
from kagami.runtime.router import RouterConfig

PUBLIC_BASE = re.compile(r"^(docker\.io/)?(library/)?python:3\.11[\w.-]*$")


def _services(compose_spec: dict) -> dict[str, dict]:
    services = compose_spec.get("services")
    assert isinstance(services, dict) and services, "docker-compose.yml defines no services"
    return services


def test_every_stack_service_and_the_router_have_a_container(compose_spec, deploy) -> None:
    """docker-compose.yml against kagami.runtime.registry: every service, with its module; nothing else
    but the router."""
    services = _services(compose_spec)
    modules = {name: deploy.service_module(s) for name, s in services.items()}
    assert modules.get("router") == "kagami.runtime.router"
    for s in SERVICES:
        assert modules.get(s.name) == s.module, f"compose service {s.name!r} must run python -m {s.module}"
    assert set(modules) == {"router", *(s.name for s in SERVICES)}, f"unexpected compose services: {sorted(modules)}"


def test_every_service_builds_from_an_existing_dockerfile_with_a_base_image_argument(compose_spec, deploy) -> None:
    for name, service in _services(compose_spec).items():
        build = service.get("build")
        assert isinstance(build, dict), f"{name}: needs a build section (context, dockerfile, args)"
        context = (deploy.COMPOSE_FILE.parent / build["context"]).resolve()
        assert context == deploy.REPO, f"{name}: build context must be the repository root, not {context}"
        dockerfile = context / build["dockerfile"]
        assert dockerfile.is_file(), f"{name}: {dockerfile} does not exist"
        assert dockerfile.is_relative_to(deploy.DEPLOY), f"{name}: Dockerfiles live under deploy/"
        text = dockerfile.read_text()
        assert re.search(r"^ARG BASE_IMAGE=\S+$", text, re.M), f"{dockerfile.name}: no ARG BASE_IMAGE=<default>"
        assert re.search(r"^FROM \$\{BASE_IMAGE\}", text, re.M), f"{dockerfile.name}: FROM must use ${{BASE_IMAGE}}"
        base = deploy.substitute(str(build["args"]["BASE_IMAGE"]))
        assert PUBLIC_BASE.match(base), f"{name}: the default base image for users must be a public python:3.11 image"
        assert deploy.substitute(str(build["args"]["BASE_IMAGE"]), {"KAGAMI_BASE_IMAGE": "kagami-base:bookworm"}) \
            == "kagami-base:bookworm", f"{name}: KAGAMI_BASE_IMAGE must select the base image"
        assert deploy.substitute(service["image"]) == "kagami:latest"


def test_dockerfile_installs_the_locked_workspace_with_the_pinned_uv(deploy) -> None:
    text = (deploy.DEPLOY / "Dockerfile").read_text()
    default_base = re.search(r"^ARG BASE_IMAGE=(\S+)$", text, re.M).group(1)
    assert PUBLIC_BASE.match(default_base)
    syncs = re.findall(r"uv sync ([^\n\\&]*)", text)
    assert syncs and all("--frozen" in s and "--no-dev" in s for s in syncs), syncs
    uv = re.search(r"^ARG UV_VERSION=(\S+)$", text, re.M).group(1)
    dev = (deploy.REPO / "dev").read_text()
    assert re.search(rf'^UV_VERSION="{re.escape(uv)}"$', dev, re.M), "Dockerfile and ./dev must pin the same uv"
    ignore = (deploy.REPO / ".dockerignore").read_text().split()
    for path in (".venv", ".git", "deploy/base/rootfs"):
        assert path in ignore, f".dockerignore must exclude {path}"


def test_every_command_is_a_project_module_that_exists(compose_spec, deploy) -> None:
    for name, service in _services(compose_spec).items():
        module = deploy.service_module(service)
        assert module.startswith("kagami."), f"{name}: {module} is not a Kagami module"
        spec = importlib.util.find_spec(module)
        assert spec is not None and spec.origin, f"{name}: module {module} does not exist"
        assert Path(spec.origin).resolve().is_relative_to(deploy.REPO), f"{name}: {module} is not from this repo"


def test_services_join_the_router_as_clients(compose_spec, deploy) -> None:
    services = _services(compose_spec)
    port = deploy.router_listen_port()
    common_env = set(env_names(CommonConfig, "KAGAMI"))
    for name, service in services.items():
        env = {k: deploy.substitute(v) for k, v in deploy.environment(service).items()}
        assert env["KAGAMI_MODE"] == "client", f"{name}: must be a Zenoh client"
        if name == "router":
            assert env["KAGAMI_CONNECT"] == f"tls/127.0.0.1:{port}", "router health check connects to itself"
            own = set(env_names(RouterConfig, "KAGAMI_ROUTER"))
        else:
            assert env["KAGAMI_CONNECT"] == f"tls/router:{port}", f"{name}: must connect to the router over TLS"
            assert service["depends_on"]["router"]["condition"] == "service_healthy"
            own = {k for k in env if k.startswith(f"KAGAMI_{name.upper()}_")}
        assert env["KAGAMI_ROBOT"] == "talos"
        unknown = set(env) - common_env - own
        assert not unknown, f"{name}: environment variables no option reads: {sorted(unknown)}"


def test_every_container_logs_in_with_only_its_own_credentials(compose_spec, deploy) -> None:
    """Authentication and access control are on by default: each container is its own principal and
    gets only the CA certificate and its own credentials folder, read-only, from the host (never the
    image); the router gets the user dictionary through --credentials and listens on TLS only."""
    principals = {p.name for p in PRINCIPALS}
    for name, service in _services(compose_spec).items():
        env = {k: deploy.substitute(v) for k, v in deploy.environment(service).items()}
        assert env.get("KAGAMI_USER") == name and name in principals, f"{name}: KAGAMI_USER must be its principal"
        mount = env["KAGAMI_CREDENTIALS"]
        volumes = sorted(deploy.substitute(v) for v in service.get("volumes", []))
        state = [v for v in volumes if not v.startswith("./credentials/")]  # the servo's latch (test below)
        assert state == (["servo-state:/var/lib/kagami"] if name == "servo" else []), f"{name}: mounts {volumes}"
        assert sorted(set(volumes) - set(state)) == sorted([f"./credentials/ca.pem:{mount}/ca.pem:ro",
                                                            f"./credentials/{name}:{mount}/{name}:ro"]), \
            f"{name}: mounts {volumes}"
        assert deploy.substitute(str(service["group_add"][0]), {"KAGAMI_CREDENTIALS_GID": "1234"}) == "1234"
        if name == "router":
            assert env["KAGAMI_ROUTER_CREDENTIALS"] == mount, "the router must enforce credentials by default"
    import json

    import zenoh

    endpoints = json.loads(zenoh.Config.from_file(str(deploy.ROUTER_CONFIG)).get_json("listen/endpoints"))
    assert all(e.startswith("tls/") for e in endpoints), f"the router must listen on TLS only: {endpoints}"
    ignore = (deploy.REPO / ".dockerignore").read_text().split()
    assert "credentials" in ignore, "credentials must never be copied into the image"


def test_service_specific_environment_names_real_options(compose_spec, deploy) -> None:
    """KAGAMI_<SERVICE>_<OPTION> set in compose must be an option the service's --help lists."""
    for name, service in _services(compose_spec).items():
        if name == "router":
            continue
        own = [k for k in deploy.environment(service) if k.startswith(f"KAGAMI_{name.upper()}_")]
        if not own:
            continue
        out = subprocess.run([sys.executable, "-m", deploy.service_module(service), "--help"],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        for var in own:
            flag = "--" + var.removeprefix(f"KAGAMI_{name.upper()}_").lower().replace("_", "-")
            assert re.search(rf"{flag}\b", out.stdout), f"{name}: {var} is no option ({flag} not in --help)"


def test_ports_bind_loopback_by_default_and_match_what_listens(compose_spec, deploy) -> None:
    services = _services(compose_spec)
    published = {}
    for name, service in services.items():
        for spec in service.get("ports", []):
            host_ip, host_port, container_port = deploy.substitute(spec).split(":")
            assert host_ip == "127.0.0.1", f"{name}: {spec} must bind 127.0.0.1 by default (KAGAMI_BIND)"
            assert 1024 <= int(host_port) < 65536
            published[name] = (spec, int(host_port), int(container_port))
    assert set(published) == {"router", "console"}, f"only the router and the console publish ports: {published}"
    assert published["router"][2] == deploy.router_listen_port() == 7447
    console_env = deploy.environment(services["console"])
    assert console_env["KAGAMI_CONSOLE_HOST"] == "0.0.0.0", "the console must listen on all container interfaces"
    assert int(console_env["KAGAMI_CONSOLE_PORT"]) == published["console"][2] == 8080
    spec = published["console"][0]
    assert deploy.substitute(spec, {"KAGAMI_BIND": "0.0.0.0", "KAGAMI_CONSOLE_HOST_PORT": "9000"}) == "0.0.0.0:9000:8080"


def test_every_service_has_a_health_check_on_its_liveliness_token(compose_spec, deploy) -> None:
    assert (deploy.DEPLOY / "healthcheck.py").is_file()
    for name, service in _services(compose_spec).items():
        test = service["healthcheck"]["test"]
        expected = "--router" if name == "router" else name
        assert test == ["CMD", "python", "deploy/healthcheck.py", expected], f"{name}: health check {test}"


def test_router_config_is_a_router_on_7447_without_multicast(deploy) -> None:
    import json

    import zenoh

    zc = zenoh.Config.from_file(str(deploy.ROUTER_CONFIG))
    assert json.loads(zc.get_json("mode")) == "router"
    assert json.loads(zc.get_json("scouting/multicast/enabled")) is False
    assert deploy.router_listen_port() == 7447


def test_compose_tool_accepts_the_file_when_installed(deploy) -> None:
    """`docker-compose config` (v1, needs no engine) validates the file against compose's schema."""
    import shutil

    tool = shutil.which("docker-compose")
    if tool is None:
        pytest.skip("docker-compose is not installed (the file's schema is checked where it is)")
    out = subprocess.run([tool, "-f", str(deploy.COMPOSE_FILE), "config", "-q"], capture_output=True, text=True,
                         timeout=120, cwd=deploy.REPO)
    assert out.returncode == 0, out.stderr


REFUSABLE = ("ulimits", "privileged", "cap_add", "sysctls", "devices", "cpu_rt_runtime", "cpu_rt_period")
"""Settings a Docker engine may refuse outright (rootless, nested in a container, some CI runners):
the container then does not start at all — seen as "error setting rlimit type 14: operation not
permitted" for the servo's `ulimits: rtprio`."""


def test_the_default_stack_asks_for_nothing_an_engine_may_refuse(compose_spec) -> None:
    """`docker compose up` must start on any engine; real-time scheduling is an override
    (deploy/compose.realtime.yml) for hosts that allow it."""
    for name, service in _services(compose_spec).items():
        asked = sorted(k for k in REFUSABLE if k in service)
        assert not asked, f"compose service {name!r} asks for {asked}: move it to an override file"


def test_the_realtime_override_gives_the_servo_an_rtprio_allowance(deploy, tmp_path) -> None:
    """deploy/compose.realtime.yml only adds the servo's RLIMIT_RTPRIO, within what the servo asks for
    (`--realtime-priority`), and merges with the default file."""
    import shutil
    from dataclasses import fields

    from kagami.servo.service import ServoConfig

    override = deploy.load_yaml(deploy.REPO / "deploy" / "compose.realtime.yml")
    assert set(override["services"]) == {"servo"}
    rtprio = override["services"]["servo"]["ulimits"]["rtprio"]
    asked = next(f.default for f in fields(ServoConfig) if f.name == "realtime_priority")
    assert 1 <= asked <= rtprio <= 99, f"servo asks for priority {asked}, the override allows {rtprio}"
    tool = shutil.which("docker-compose")
    if tool is None:
        pytest.skip("docker-compose is not installed (the merge is checked where it is)")
    out = subprocess.run([tool, "-f", str(deploy.COMPOSE_FILE), "-f", "deploy/compose.realtime.yml", "config"],
                         capture_output=True, text=True, timeout=120, cwd=deploy.REPO)
    assert out.returncode == 0, out.stderr
    merged_file = tmp_path / "merged.yml"
    merged_file.write_text(out.stdout)
    merged = deploy.load_yaml(merged_file)["services"]
    assert merged["servo"]["ulimits"]["rtprio"] == rtprio
    assert merged["servo"]["command"] == ["python", "-m", "kagami.servo"], "the override must not replace the servo"
    assert all("ulimits" not in s for n, s in merged.items() if n != "servo")
