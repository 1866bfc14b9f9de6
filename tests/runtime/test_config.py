"""Typed config: flags override environment, environment overrides defaults, errors are clear."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import pytest

from kagami.runtime import config as c
from kagami.runtime.registry import local_endpoint
from kagami.runtime.service import parse_service_args
from kagami.runtime.session import zenoh_config


@dataclass(frozen=True)
class Demo:
    rate_hz: float = c.opt(200.0, "rate")
    name: str = c.opt("x", "a name")
    enabled: bool = c.opt(False, "a switch")
    pairs: tuple[str, ...] = c.opt(("a",), "names")
    kind: Literal["fast", "slow"] = c.opt("fast", "a choice")
    limit: float | None = c.opt(None, "optional")


def test_defaults() -> None:
    assert c.parse(Demo, [], env={}) == Demo()


def test_flags_and_env_precedence() -> None:
    env = {"KAGAMI_RATE_HZ": "50", "KAGAMI_NAME": "env", "KAGAMI_ENABLED": "yes", "KAGAMI_PAIRS": "p,q"}
    cfg = c.parse(Demo, ["--name", "flag", "--kind", "slow", "--limit", "2.5"], env=env)
    assert cfg == Demo(rate_hz=50.0, name="flag", enabled=True, pairs=("p", "q"), kind="slow", limit=2.5)


def test_bad_values_exit_with_message(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        c.parse(Demo, ["--rate-hz", "fast"], env={})
    assert "not a valid float" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        c.parse(Demo, ["--kind", "medium"], env={})
    with pytest.raises(SystemExit, match="KAGAMI_ENABLED"):
        c.parse(Demo, [], env={"KAGAMI_ENABLED": "maybe"})


def test_service_args_split_common_and_own(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("KAGAMI_SYNC_RATE_HZ", "100")
    monkeypatch.setenv("KAGAMI_ROBOT", "g1")
    common, own = parse_service_args("sync", Demo, ["--connect", "tcp/127.0.0.1:1234", "--mode", "client"])
    assert own.rate_hz == 100.0
    assert common.robot == "g1"
    assert common.zenoh.connect == ("tcp/127.0.0.1:1234",)
    assert common.zenoh.mode == "client"


def test_mutable_default_refused() -> None:
    with pytest.raises(TypeError):
        c.opt([1], "no lists")


def test_embedded_stack_defaults() -> None:
    zc = zenoh_config(c.ZenohConfig(), "sync")
    assert local_endpoint("sync") in zc.get_json("listen/endpoints")
    connect = zc.get_json("connect/endpoints")
    assert local_endpoint("sync") not in connect and local_endpoint("sim") in connect
    assert zc.get_json("scouting/multicast/enabled") is False or zc.get_json("scouting/multicast/enabled") == "false"
    with pytest.raises(ValueError, match="--connect"):
        zenoh_config(c.ZenohConfig(mode="client"), "sync")



@dataclass(frozen=True)
class Core:
    gain: float = c.opt(2.0, "a core setting")
    mode: Literal["a", "b"] = c.opt("a", "another")


@dataclass(frozen=True)
class WithCore:
    first: int = c.opt(1, "an option of the service's own")
    core: Core = c.nest(Core)
    last: str = c.opt("z", "another one")


def test_nested_core_settings_are_options_of_the_same_names(capsys: pytest.CaptureFixture[str]) -> None:
    assert c.parse(WithCore, [], env={}) == WithCore()
    cfg = c.parse(WithCore, ["--gain", "3", "--last", "y"], env={"KAGAMI_MODE": "b"})
    assert cfg == WithCore(last="y", core=Core(gain=3.0, mode="b"))
    assert c.env_names(WithCore, "KAGAMI") == ["KAGAMI_FIRST", "KAGAMI_GAIN", "KAGAMI_MODE", "KAGAMI_LAST"]
    with pytest.raises(SystemExit):
        c.parse(WithCore, ["--help"], env={})
    out = capsys.readouterr().out
    assert "a core setting [default: 2.0]" in out and "core options" not in out


@dataclass(frozen=True)
class CoreWithInternal:
    rate: float = c.opt(2.0, "a core setting")
    snapshots: bool = field(default=False, metadata={"internal": True})


def test_internal_core_settings_are_not_options(capsys: pytest.CaptureFixture[str]) -> None:
    """A core setting the service sets itself is no flag and no environment variable."""
    assert c.env_names(CoreWithInternal, "KAGAMI") == ["KAGAMI_RATE"]
    assert c.parse(CoreWithInternal, [], env={"KAGAMI_SNAPSHOTS": "true"}) == CoreWithInternal()
    with pytest.raises(SystemExit):
        c.parse(CoreWithInternal, ["--snapshots", "true"], env={})
    with pytest.raises(SystemExit):
        c.parse(CoreWithInternal, ["--help"], env={})
    assert "--snapshots" not in capsys.readouterr().out


@dataclass(frozen=True)
class WithProfile:
    profile: str = c.profile_opt("robot profile")


@pytest.mark.parametrize("service,cls", [("retarget", "RetargetConfig"), ("servo", "ServoConfig"),
                                         ("sim", "SimConfig"), ("console", "ConsoleConfig"), ("demo", None)])
def test_profile_defaults_from_robot(monkeypatch: pytest.MonkeyPatch, service: str, cls: str | None) -> None:
    import importlib

    config = getattr(importlib.import_module(f"kagami.{service}.service"), cls) if cls else WithProfile
    monkeypatch.delenv("KAGAMI_ROBOT", raising=False)
    monkeypatch.delenv(f"KAGAMI_{service.upper()}_PROFILE", raising=False)
    assert parse_service_args(service, config, ["--robot", "g1"])[1].profile == "g1"
    assert parse_service_args(service, config, [])[1].profile == "talos"  # the default --robot
    assert parse_service_args(service, config, ["--robot", "g1", "--profile", "icub"])[1].profile == "icub"
    monkeypatch.setenv("KAGAMI_ROBOT", "romeo")
    assert parse_service_args(service, config, [])[1].profile == "romeo"
    monkeypatch.setenv(f"KAGAMI_{service.upper()}_PROFILE", "talos")
    assert parse_service_args(service, config, [])[1].profile == "talos"
