"""Two emulated hosts on this machine: two network namespaces joined by a veth pair.

Each namespace has its own loopback and one veth end with an address of a private test subnet,
plus a multicast route so that DDS discovery works as on a LAN.  Nodes run in a namespace under
``ip netns exec``.  Needs root (CAP_SYS_ADMIN and CAP_NET_ADMIN); :func:`netns_unavailable` says why
not where it cannot work, so a test can skip with that message.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from dataclasses import dataclass
from typing import Iterator, List, Optional, Tuple


@dataclass(frozen=True)
class Host:
    """One emulated host: its network namespace and its address on the link."""

    netns: str
    address: str

    def exec_prefix(self) -> List[str]:
        """The command prefix that runs a program on this host."""
        return ["ip", "netns", "exec", self.netns]


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


def netns_unavailable() -> Optional[str]:
    """``None`` if network namespaces can be created here, else the reason they cannot."""
    if shutil.which("ip") is None:
        return "the 'ip' command (iproute2) is not installed"
    if os.geteuid() != 0:
        return "creating network namespaces needs root (CAP_SYS_ADMIN, CAP_NET_ADMIN)"
    probe = f"csmc_probe_{os.getpid()}"
    r = _ip("netns", "add", probe)
    if r.returncode != 0:
        return f"'ip netns add' failed: {r.stderr.strip() or r.stdout.strip()}"
    _ip("netns", "del", probe)
    return None


@contextlib.contextmanager
def two_hosts(tag: int) -> Iterator[Tuple[Host, Host]]:
    """Two hosts ``(a, b)`` on a link of their own (subnet ``10.231.<tag % 250>.0/24``), removed
    on exit, also when the body raises."""
    net = f"10.231.{tag % 250}"
    a = Host(f"csmc_a_{os.getpid()}_{tag}", f"{net}.1")
    b = Host(f"csmc_b_{os.getpid()}_{tag}", f"{net}.2")
    created: List[str] = []
    try:
        for h in (a, b):
            _check(_ip("netns", "add", h.netns))
            created.append(h.netns)
        va, vb = f"csa{tag % 10000}", f"csb{tag % 10000}"
        _check(_ip("link", "add", va, "type", "veth", "peer", "name", vb))
        for h, dev in ((a, va), (b, vb)):
            _check(_ip("link", "set", dev, "netns", h.netns))
            _check(_ip("-n", h.netns, "addr", "add", f"{h.address}/24", "dev", dev))
            _check(_ip("-n", h.netns, "link", "set", dev, "up"))
            _check(_ip("-n", h.netns, "link", "set", "lo", "up"))
            _check(_ip("-n", h.netns, "route", "add", "224.0.0.0/4", "dev", dev))
        yield a, b
    finally:
        for name in created:  # deleting a namespace deletes its veth end and with it the pair
            _ip("netns", "del", name)


def _check(r: subprocess.CompletedProcess) -> None:
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(r.args)} failed: {r.stderr.strip() or r.stdout.strip()}")
