"""The operator's latch, kept on disk so it survives a crash and restart of the servo (issue 18).

A latched e-stop or stop is a decision of the operator; only the operator undoes it (``reset`` /
``resume``). Held in memory alone it died with the process: a SIGKILLed servo restarted by
``kagami up`` went back to tracking on its own. So the servo keeps a small record in its state
directory — which latch holds (``estop``, ``stop`` or ``none``) and whether the servo is running —
written atomically (a temporary file in the same directory, fsync, rename, fsync of the directory)
on every change of the latch, at start and at a clean exit.

Why a file the servo owns rather than a latched value kept by another party (a Zenoh
AdvancedPublisher cache, the console, a storage): the servo is the party that enforces the e-stop,
so it must know the latch at start without any other process being up; a value held elsewhere is
lost when that party restarts too, or arrives late (a restarted servo would run before it heard
the latch). A file in a volume survives both, and the rename makes a torn write impossible.

At start (:func:`start_mode`):

* no record: a first clean start, auto-start as before;
* latch ``estop``: estop (reset, then resume, needed);
* latch ``stop``: halted, resume needed;
* no latch but ``running`` still set (the last run never exited cleanly: a crash, a SIGKILL, a
  power cut): halted, resume needed — a crashed servo never restarts into motion;
* an unreadable record: halted, resume needed (safe state; counted and logged by the service).

Pure file I/O and pure functions; no Zenoh.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

from . import modes

Latch = Literal["estop", "stop", "none"]
LATCHES: tuple[str, ...] = ("estop", "stop", "none")
VERSION = 1


@dataclass(frozen=True)
class LatchRecord:
    """What the state file holds."""

    latch: Latch = "none"
    running: bool = False
    """Set while a servo runs; cleared by a clean exit (still set at start = the last run crashed)."""
    reason: str = ""
    wall_ns: int = 0
    """Wall clock of the write, ns (for the operator reading the file)."""


class LatchFileError(ValueError):
    """The state file exists but cannot be read as a record (the servo starts halted)."""


def state_file(state_dir: Path, robot: str, service_id: str) -> Path:
    """``<state_dir>/servo-<robot>-<service_id>.json`` (names reduced to safe characters)."""
    safe = re.compile(r"[^A-Za-z0-9_.-]")
    return state_dir / f"servo-{safe.sub('_', robot)}-{safe.sub('_', service_id)}.json"


def load(path: Path) -> LatchRecord | None:
    """The record, None when there is none (raises :class:`LatchFileError` when unreadable)."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise LatchFileError(f"cannot read {path.name}: {exc}") from exc
    try:
        doc = json.loads(raw)
        latch, running = doc["latch"], doc["running"]
        if doc.get("version") != VERSION or latch not in LATCHES or not isinstance(running, bool):
            raise ValueError(f"unexpected content (version {doc.get('version')!r}, latch {latch!r})")
        return LatchRecord(latch=latch, running=running, reason=str(doc.get("reason", ""))[:200],
                           wall_ns=int(doc.get("wall_ns", 0)))
    except (ValueError, KeyError, TypeError) as exc:
        raise LatchFileError(f"{path.name} is not a latch record: {exc}") from exc


def save(path: Path, record: LatchRecord) -> None:
    """Write the record atomically and durably: temporary file, fsync, rename over, fsync the directory."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    data = json.dumps({"version": VERSION, **asdict(record)}).encode()
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def start_mode(record: LatchRecord | None, *, auto_start: bool, unreadable: bool = False) -> modes.ModeState:
    """The servo's mode at start from the record of the last run (see the module doc)."""
    if unreadable:
        return modes.ModeState("halted", "state file unreadable: resume needed", auto_start=False)
    if record is None:
        return modes.ModeState(auto_start=auto_start)
    if record.latch == "estop":
        return modes.ModeState("estop", "e-stop latched before restart: reset, then resume", auto_start=False)
    if record.latch == "stop":
        return modes.ModeState("halted", "stopped before restart: resume needed", auto_start=False)
    if record.running:
        return modes.ModeState("halted", "restarted after a crash: resume needed", auto_start=False)
    return modes.ModeState(auto_start=auto_start)


def start_latch(record: LatchRecord | None, *, unreadable: bool = False) -> Latch:
    """The latch the new run starts with: a crash or an unreadable file counts as a stop."""
    if unreadable:
        return "stop"
    if record is None:
        return "none"
    if record.latch == "none" and record.running:
        return "stop"
    return record.latch


def latch_after(before: Latch, mode_before: modes.Mode, mode_after: modes.Mode, command: modes.Command | None) -> Latch:
    """The operator latch after one mode step: an e-stop latches ``estop``; a stop, or a reset out
    of the e-stop, latches ``stop``; entering tracking (resume, or the first clean auto-start)
    releases it; anything else (a stale input halting the servo, floating on contact) keeps it."""
    if mode_after == "estop":
        return "estop"
    if mode_after == "halted" and (command == "stop" or (command == "reset" and mode_before == "estop")):
        return "stop"
    if mode_after == "tracking":
        return "none"
    return before
