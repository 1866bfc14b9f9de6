"""Typed config: flags override environment, environment overrides defaults, errors are clear."""

from __future__ import annotations

from dataclasses import dataclass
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

