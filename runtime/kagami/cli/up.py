"""``kagami up``: the embedded local stack, every service its own OS process.

Zenoh runs peer-to-peer on loopback with no router and no multicast: each service listens on its
own port (7447 + its port index in kagami.runtime.registry) and connects to the others. A crashed
service is restarted with exponential backoff; one that exits 2 (bad configuration) is not.
Ctrl-C (or SIGTERM) stops every service cleanly. ``--body SPEC`` is passed to perception (e.g.
``--body depth:sim:CLIP.bvh``: perception runs the simulated depth camera and the body detector,
so the stack shows camera → detector → sync → retarget → servo → sim). The embedded stack is open
(no authentication, no access control): it says so at start; the router deployment is the
authenticated one.
"""

from __future__ import annotations

import argparse
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from kagami.runtime.registry import LOCAL_BASE_PORT, local_endpoint, local_mesh, service, service_names
from kagami.runtime.service import EXIT_USAGE

BACKOFF_MAX_S = 30.0
STABLE_S = 30.0
"""A service that ran this long before crashing restarts with the initial backoff again."""

OPEN_WARNING = ("security: this embedded loopback stack is OPEN: no authentication, no access control, no TLS; "
                "any process on this machine can publish any key (robot/command, servo/command included). For "
                "several machines or a real robot use the router deployment with credentials (`kagami certs`, "
                "docker-compose.yml, README: Security)")
"""Said at every start of ``kagami up`` (the embedded stack trusts every local process)."""

_URL = re.compile(r"https?://[^\s\"']+")


@dataclass
class Child:
    name: str
    cmd: list[str]
    proc: subprocess.Popen | None = None
    started: float = 0.0
    backoff: float = 1.0
    restarts: int = 0
    retired: str = ""
    next_start: float = 0.0
    threads: list[threading.Thread] = field(default_factory=list)


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM when ``kagami up`` dies, even by SIGKILL (Linux)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: children are still stopped on a normal exit
        pass


def _pump(child: Child, stream, out_lock: threading.Lock, on_line) -> None:  # noqa: ANN001
    for raw in iter(stream.readline, b""):
        line = raw.decode(errors="replace").rstrip()
        with out_lock:
            print(f"[{child.name:<10}] {line}", flush=True)
        on_line(child, line)
    stream.close()


def service_command(name: str, base_port: int, extra: Sequence[str]) -> list[str]:
    """Command line of one stack service: its own loopback port, connected to all the others."""
    return [sys.executable, "-m", service(name).module, "--listen", local_endpoint(name, base_port),
            "--connect", ",".join(local_mesh(name, base_port)), *extra]


def stack_children(services: Sequence[str], base_port: int, extra: Sequence[str], *, body: str = "") -> list[Child]:
    """One child per service; ``body`` (when given) is perception's ``--body``."""
    own = {"perception": ["--body", body]} if body else {}
    return [Child(s, service_command(s, base_port, [*extra, *own.get(s, [])])) for s in services]


class Supervisor:
    def __init__(self, children: Sequence[Child]) -> None:
        self.children = list(children)
        self.stop = threading.Event()
        self.out_lock = threading.Lock()
        self.console_url: str | None = None

    def say(self, text: str) -> None:
        with self.out_lock:
            print(f"[kagami up ] {text}", flush=True)

    def _on_line(self, child: Child, line: str) -> None:
        if child.name == "console" and self.console_url is None:
            m = _URL.search(line)
            if m:
                self.console_url = m.group(0)
                self.say(f"console ready: open {self.console_url} in a browser")

    def start(self, child: Child) -> None:
        child.proc = subprocess.Popen(child.cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      start_new_session=True, preexec_fn=_die_with_parent)
        child.started = time.monotonic()
        t = threading.Thread(target=_pump, args=(child, child.proc.stdout, self.out_lock, self._on_line), daemon=True)
        t.start()
        child.threads = [t]

    def poll(self) -> None:
        now = time.monotonic()
        for c in self.children:
            if c.retired:
                continue
            if c.proc is None:
                if now >= c.next_start:
                    self.start(c)
                continue
            code = c.proc.poll()
            if code is None:
                continue
            for t in c.threads:
                t.join(1.0)
            c.proc = None
            if code == EXIT_USAGE:
                c.retired = "configuration error"
                self.say(f"{c.name}: exited with a configuration error (code 2); fix it and run again")
            else:
                if now - c.started > STABLE_S:
                    c.backoff = 1.0
                c.restarts += 1
                c.next_start = now + c.backoff
                self.say(f"{c.name}: exited with code {code}; restart #{c.restarts} in {c.backoff:.0f} s")
                c.backoff = min(BACKOFF_MAX_S, c.backoff * 2)

    def shutdown(self, timeout: float = 10.0) -> None:
        running = [c for c in self.children if c.proc is not None and c.proc.poll() is None]
        for c in running:
            c.proc.send_signal(signal.SIGTERM)  # type: ignore[union-attr]
        deadline = time.monotonic() + timeout
        for c in running:
            try:
                c.proc.wait(max(0.1, deadline - time.monotonic()))  # type: ignore[union-attr]
            except subprocess.TimeoutExpired:
                self.say(f"{c.name}: did not stop within {timeout:.0f} s; killing it")
                c.proc.kill()  # type: ignore[union-attr]
                c.proc.wait(5)  # type: ignore[union-attr]

    def run(self) -> int:
        self.say(f"starting {', '.join(c.name for c in self.children)} (Zenoh peer-to-peer on loopback, "
                 "no router); Ctrl-C stops everything")
        self.say("console (when it is up): http://127.0.0.1:8080 — the console prints its exact URL")
        try:
            while not self.stop.is_set():
                self.poll()
                if all(c.retired for c in self.children):
                    self.say("no service left running")
                    break
                self.stop.wait(0.2)
        finally:
            self.say("stopping every service")
            self.shutdown()
            self.say("stopped")
        return 0


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="kagami up", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    known = service_names()
    parser.add_argument("--only", default="", help=f"comma-separated subset of: {', '.join(known)}")
    parser.add_argument("--skip", default="", help="comma-separated services not to start")
    parser.add_argument("--robot", default="", help="robot profile/namespace for every service (default: talos)")
    parser.add_argument("--base-port", type=int, default=LOCAL_BASE_PORT,
                        help="service i listens on tcp/127.0.0.1:BASE+i (default: %(default)s)")
    parser.add_argument("--body", default="", help="perception's body source (its --body: synthetic, bvh:FILE, "
                                                  "depth, depth:sim:CLIP.bvh, depth:rec:DIR, depth:realsense, none)")
    args = parser.parse_args(list(argv))
    only = [s for s in args.only.split(",") if s]
    skip = {s for s in args.skip.split(",") if s}
    unknown = [s for s in [*only, *skip] if s not in known]
    if unknown:
        print(f"kagami up: unknown service(s) {', '.join(unknown)}; known: {', '.join(known)}", file=sys.stderr)
        return 2
    services = [s for s in (only or known) if s not in skip]
    extra = ["--robot", args.robot] if args.robot else []
    sup = Supervisor(stack_children(services, args.base_port, extra, body=args.body))

    def on_signal(signum: int, _frame: object) -> None:
        sup.stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    for s in services:
        sup.say(f"{s}: listens on {local_endpoint(s, args.base_port)}")
    sup.say(OPEN_WARNING)
    return sup.run()
