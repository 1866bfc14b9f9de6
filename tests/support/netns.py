"""Two hosts on one machine from Linux network namespaces, joined by a veth pair, for the partition
and lossy-link faults of issue 18 (needs root or CAP_NET_ADMIN, ``ip`` from iproute2 and ``nft``).

Host ``a`` and host ``b`` each get a namespace; the ``a``–``b`` veth pair is the link under test.
A second veth pair joins ``b`` to the caller's namespace (the test's own Zenoh session observes
there; it is never faulted). Faults are packet filters and queueing disciplines on the ``a``–``b``
link, in both directions:

* :meth:`TwoHosts.partition` drops every packet (a pulled cable: no RST, no carrier change);
* :meth:`TwoHosts.degrade` drops a share of the packets at random (``nft numgen``) and adds delay:
  ``tc netem delay`` where the kernel has ``sch_netem``, else a slow link (``tc tbf`` rate limit,
  whose queue is the delay);
* :meth:`TwoHosts.heal` removes both.
"""

from __future__ import annotations

import shutil
import subprocess
import uuid
from collections.abc import Sequence


def _run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=20)


def unavailable() -> str | None:
    """Why network namespaces cannot be built here (None when they can)."""
    for tool in ("ip", "nft", "tc"):
        if shutil.which(tool) is None:
            return f"`{tool}` not found (Debian packages iproute2, nftables)"
    probe = f"kprobe{uuid.uuid4().hex[:6]}"
    r = _run("ip", "netns", "add", probe)
    if r.returncode != 0:
        return f"cannot create a network namespace (root or CAP_NET_ADMIN needed): {r.stderr.strip()}"
    try:
        r = _run("ip", "netns", "exec", probe, "nft", "add", "table", "inet", "probe")
        if r.returncode != 0:
            return f"nft does not work in a network namespace: {r.stderr.strip()}"
    finally:
        _run("ip", "netns", "del", probe)
    return None


def netem_available() -> bool:
    """Whether the kernel has ``sch_netem`` (delay and jitter); else :meth:`TwoHosts.degrade` rate-limits."""
    probe = f"kprobe{uuid.uuid4().hex[:6]}"
    if _run("ip", "netns", "add", probe).returncode != 0:
        return False
    try:
        return _run("ip", "netns", "exec", probe, "tc", "qdisc", "add", "dev", "lo", "root", "netem",
                    "delay", "1ms").returncode == 0
    finally:
        _run("ip", "netns", "del", probe)


class TwoHosts:
    """Namespaces ``a`` and ``b``; ``b`` reachable from ``a`` at :attr:`b_from_a` and from the caller
    at :attr:`b_from_here`. Always :meth:`close` (a context manager)."""

    def __init__(self) -> None:
        tag = uuid.uuid4().hex[:6]
        self.ns = {"a": f"kagami-{tag}-a", "b": f"kagami-{tag}-b"}
        self.dev = {"a": f"ka{tag}", "b": f"kb{tag}"}
        mgmt_here, mgmt_b = f"km{tag}", f"kn{tag}"
        n = int(tag, 16)
        net = f"10.{(n >> 8) % 200 + 20}.{n % 256}"  # this run's own /29 (the caller's side holds .5)
        self.a_addr, self.b_from_a, self.here_addr, self.b_from_here = f"{net}.1", f"{net}.2", f"{net}.5", f"{net}.6"
        self._made: list[str] = []
        self._mgmt = mgmt_here
        try:
            for ns in self.ns.values():
                self._ip("netns", "add", ns)
                self._made.append(ns)
                self._ip("-n", ns, "link", "set", "lo", "up")
            self._ip("link", "add", self.dev["a"], "type", "veth", "peer", "name", self.dev["b"])
            self._ip("link", "set", self.dev["a"], "netns", self.ns["a"])
            self._ip("link", "set", self.dev["b"], "netns", self.ns["b"])
            self._ip("link", "add", mgmt_here, "type", "veth", "peer", "name", mgmt_b)
            self._ip("link", "set", mgmt_b, "netns", self.ns["b"])
            for ns, dev, addr in ((self.ns["a"], self.dev["a"], self.a_addr), (self.ns["b"], self.dev["b"], self.b_from_a),
                                  (self.ns["b"], mgmt_b, self.b_from_here)):
                self._ip("-n", ns, "addr", "add", f"{addr}/30", "dev", dev)
                self._ip("-n", ns, "link", "set", dev, "up")
            self._ip("addr", "add", f"{self.here_addr}/30", "dev", mgmt_here)
            self._ip("link", "set", mgmt_here, "up")
            for host in ("a", "b"):
                self._nft(host, "add", "table", "inet", "kagami")
                self._nft(host, "add", "chain", "inet", "kagami", "in",
                          "{ type filter hook input priority 0; policy accept; }")
        except Exception:
            self.close()
            raise

    def _ip(self, *args: str) -> None:
        r = _run("ip", *args)
        if r.returncode != 0:
            raise RuntimeError(f"ip {' '.join(args)}: {r.stderr.strip()}")

    def _nft(self, host: str, *args: str) -> None:
        r = _run("ip", "netns", "exec", self.ns[host], "nft", *args)
        if r.returncode != 0:
            raise RuntimeError(f"nft {' '.join(args)} in {host}: {r.stderr.strip()}")

    def _tc(self, host: str, *args: str) -> None:
        r = _run("ip", "netns", "exec", self.ns[host], "tc", *args)
        if r.returncode != 0:
            raise RuntimeError(f"tc {' '.join(args)} in {host}: {r.stderr.strip()}")

    def prefix(self, host: str) -> list[str]:
        """Command prefix that runs a program on ``host``."""
        return ["ip", "netns", "exec", self.ns[host]]

    def partition(self) -> None:
        """Drop every packet on the ``a``–``b`` link, both ways."""
        for host in ("a", "b"):
            self._nft(host, "add", "rule", "inet", "kagami", "in", "iifname", self.dev[host], "drop")

    def degrade(self, loss_pct: float, delay_ms: float = 20.0, rate_kbit: int = 2000) -> str:
        """A lossy, slow link: ``loss_pct`` % of the packets dropped at random each way, and ``delay_ms``
        of netem delay (± 25 % jitter) — or, without netem, a ``rate_kbit`` token bucket. Says which."""
        threshold = int(loss_pct * 100)  # of 10000
        for host in ("a", "b"):
            self._nft(host, "add", "rule", "inet", "kagami", "in", "iifname", self.dev[host],
                      "numgen", "random", "mod", "10000", "<", str(threshold), "drop")
        if netem_available():
            for host in ("a", "b"):
                self._tc(host, "qdisc", "add", "dev", self.dev[host], "root", "netem", "delay", f"{delay_ms}ms",
                         f"{delay_ms / 4}ms")
            return f"loss {loss_pct}% each way, netem delay {delay_ms}±{delay_ms / 4} ms"
        for host in ("a", "b"):
            self._tc(host, "qdisc", "add", "dev", self.dev[host], "root", "tbf", "rate", f"{rate_kbit}kbit",
                     "burst", "16kbit", "latency", "200ms")
        return f"loss {loss_pct}% each way, rate {rate_kbit} kbit/s each way (tbf; no sch_netem in this kernel)"

    def heal(self) -> None:
        """The link as built: no filter, no queueing discipline."""
        for host in ("a", "b"):
            self._nft(host, "flush", "chain", "inet", "kagami", "in")
            _run("ip", "netns", "exec", self.ns[host], "tc", "qdisc", "del", "dev", self.dev[host], "root")

    def close(self) -> None:
        """Delete both namespaces (their veth ends and every link with them)."""
        _run("ip", "link", "del", self._mgmt)
        for ns in self._made:
            _run("ip", "netns", "del", ns)
        self._made = []

    def __enter__(self) -> TwoHosts:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def host_args(endpoint: str, robot: str = "talos") -> Sequence[str]:
    """Flags that join a service on one of the hosts to the router at ``endpoint`` as a client."""
    return ["--robot", robot, "--mode", "client", "--connect", endpoint, "--lease-ms", "2000"]
