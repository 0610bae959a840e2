"""Separate network hosts on one machine: Linux network namespaces on a bridge.

``Lan(hosts)`` makes one namespace per host name, each with its own address on a
private /24 joined by a bridge in the root namespace (which also gets an address,
.254, for the test's own observer), and an /etc/netns/<ns>/hosts file that names
every host, so that endpoints such as ``tcp/router:7447`` resolve as they do on a
compose network. Nothing is routed beyond the bridge: the namespaces have no
default route, and the bridge is enslaved to no real interface.

Every namespace, veth and the bridge carry one random per-run prefix, and
``Lan.close`` removes all of them (also when a test fails); ``residue`` lists
whatever of this run is still there. Needs root and iproute2's ``ip``.
"""

from __future__ import annotations

import ipaddress
import os
import random
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

NETNS_ETC = Path("/etc/netns")


def unavailable() -> str | None:
    """Why namespaces cannot be made here, or None when they can."""
    if os.geteuid() != 0:
        return "network namespaces need root (CI runs as root)"
    if shutil.which("ip") is None:
        return "iproute2's ip is not installed"
    return None


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=10)


def _free_subnet(rng: random.Random) -> ipaddress.IPv4Network:
    """A 10.x.y.0/24 that no address or route of this machine is in."""
    taken = _ip("-4", "addr").stdout + _ip("-4", "route").stdout
    for _ in range(100):
        net = ipaddress.IPv4Network(f"10.{rng.randint(128, 254)}.{rng.randint(0, 254)}.0/24")
        if f"10.{net.network_address.packed[1]}.{net.network_address.packed[2]}." not in taken:
            return net
    raise RuntimeError("no free 10.x.y.0/24 for the test network")


@dataclass(frozen=True, slots=True)
class Host:
    name: str
    """The host's name on the network (a compose service's name)."""
    ns: str
    address: str
    veth: str
    """The root-namespace end of its link (down = the host is cut off)."""


class Lan:
    def __init__(self, names: Sequence[str], seed: int | None = None) -> None:
        rng = random.Random(seed)
        self.prefix = f"uv{rng.getrandbits(16):04x}"
        self.subnet = _free_subnet(rng)
        addrs = list(self.subnet.hosts())
        self.bridge = f"{self.prefix}br"
        self.gateway = str(addrs[253])
        self.hosts = {
            name: Host(name, f"{self.prefix}-{name}", str(addrs[k]), f"{self.prefix}h{k}")
            for k, name in enumerate(names)
        }

    def __enter__(self) -> Lan:
        try:
            self._create()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def _create(self) -> None:
        plen = self.subnet.prefixlen
        _ip("link", "add", self.bridge, "type", "bridge")
        _ip("addr", "add", f"{self.gateway}/{plen}", "dev", self.bridge)
        _ip("link", "set", self.bridge, "up")
        names = "\n".join(f"{h.address} {h.name}" for h in self.hosts.values())
        for k, h in enumerate(self.hosts.values()):
            peer = f"{self.prefix}n{k}"
            _ip("netns", "add", h.ns)
            etc = NETNS_ETC / h.ns
            etc.mkdir(parents=True, exist_ok=True)
            (etc / "hosts").write_text(f"127.0.0.1 localhost\n{names}\n")
            _ip("link", "add", h.veth, "type", "veth", "peer", "name", peer)
            _ip("link", "set", h.veth, "master", self.bridge)
            _ip("link", "set", h.veth, "up")
            _ip("link", "set", peer, "netns", h.ns)
            ns = ("-n", h.ns)
            _ip(*ns, "link", "set", peer, "name", "eth0")
            _ip(*ns, "addr", "add", f"{h.address}/{plen}", "dev", "eth0")
            _ip(*ns, "link", "set", "eth0", "up")
            _ip(*ns, "link", "set", "lo", "up")
            # zenoh's multicast scouting (224.0.0.224) goes out of eth0, onto the bridge only.
            _ip(*ns, "route", "add", "224.0.0.0/4", "dev", "eth0")

    def argv(self, host: str, command: Sequence[str]) -> list[str]:
        """``command`` run inside ``host``'s namespace (ip netns exec execs it: same PID)."""
        return ["ip", "netns", "exec", self.hosts[host].ns, *command]

    def cut(self, host: str) -> None:
        _ip("link", "set", self.hosts[host].veth, "down")

    def restore(self, host: str) -> None:
        _ip("link", "set", self.hosts[host].veth, "up")

    def close(self) -> None:
        for h in self.hosts.values():
            _ip("link", "del", h.veth, check=False)  # deletes both ends
            _ip("netns", "del", h.ns, check=False)
            shutil.rmtree(NETNS_ETC / h.ns, ignore_errors=True)
        _ip("link", "del", self.bridge, check=False)

    def residue(self) -> list[str]:
        """Namespaces, links and /etc/netns entries of this run that still exist."""
        left = [line.split()[0] for line in _ip("netns", "list").stdout.splitlines() if self.prefix in line]
        left += [line for line in _ip("-o", "link").stdout.splitlines() if self.prefix in line]
        if NETNS_ETC.is_dir():
            left += [str(p) for p in NETNS_ETC.iterdir() if p.name.startswith(self.prefix)]
        return left
