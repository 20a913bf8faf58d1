"""Throw-away network namespaces for multi-host tests: a router namespace with a
bridge, and host namespaces joined to it by veth pairs (10.77.0.0/24 inside these
namespaces only). Needs root and ``ip netns``; :func:`available` says whether it works.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass, field

SUBNET_PREFIX = "10.77.0."


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


def available() -> tuple[bool, str]:
    """(True, "") when network namespaces can be made here, else (False, why)."""
    if os.geteuid() != 0:
        return False, "needs root"
    name = f"lbgprobe{os.getpid() % 100000}"
    try:
        r = _ip("netns", "add", name, check=False)
    except FileNotFoundError:
        return False, "no `ip` command"
    if r.returncode != 0:
        return False, f"ip netns add failed: {r.stderr.strip()}"
    _ip("netns", "del", name, check=False)
    return True, ""


@dataclass
class Network:
    """``router`` namespace with bridge ``br0`` at .1; each host gets .2, .3, ... on
    ``eth0``, linked by a veth whose router-side end is ``links[host]``."""

    tag: str
    hosts: tuple[str, ...]
    router: str = ""
    ns: dict[str, str] = field(default_factory=dict)
    addr: dict[str, str] = field(default_factory=dict)
    links: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.router = f"lbg{self.tag}rt"
        self.addr["router"] = SUBNET_PREFIX + "1"
        for i, host in enumerate(self.hosts):
            self.ns[host] = f"lbg{self.tag}{host[:4]}"
            self.addr[host] = SUBNET_PREFIX + str(i + 2)
            self.links[host] = f"v{self.tag}{host[:4]}"[:15]

    def create(self) -> Network:
        try:
            _ip("netns", "add", self.router)
            _ip("-n", self.router, "link", "set", "lo", "up")
            _ip("-n", self.router, "link", "add", "br0", "type", "bridge")
            _ip("-n", self.router, "addr", "add", self.addr["router"] + "/24", "dev", "br0")
            _ip("-n", self.router, "link", "set", "br0", "up")
            for host in self.hosts:
                ns, link = self.ns[host], self.links[host]
                _ip("netns", "add", ns)
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", self.router, "link", "add", link, "type", "veth", "peer", "name", "eth0", "netns", ns)
                _ip("-n", self.router, "link", "set", link, "master", "br0", "up")
                _ip("-n", ns, "addr", "add", self.addr[host] + "/24", "dev", "eth0")
                _ip("-n", ns, "link", "set", "eth0", "up")
        except subprocess.CalledProcessError as exc:
            self.remove()
            raise RuntimeError(f"creating namespaces failed: {' '.join(exc.cmd)}: {exc.stderr.strip()}") from None
        return self

    def cut(self, host: str) -> None:
        """Take the host's link down (both ends: nothing gets through either way)."""
        _ip("-n", self.router, "link", "set", self.links[host], "down")
        _ip("-n", self.ns[host], "link", "set", "eth0", "down")

    def restore(self, host: str) -> None:
        _ip("-n", self.ns[host], "link", "set", "eth0", "up")
        _ip("-n", self.router, "link", "set", self.links[host], "up")

    def exec_argv(self, host: str, argv: list[str]) -> list[str]:
        ns = self.router if host == "router" else self.ns[host]
        return ["ip", "netns", "exec", ns, *argv]

    def remove(self) -> None:
        for ns in [*self.ns.values(), self.router]:
            _ip("netns", "del", ns, check=False)  # deleting a namespace deletes its veth ends too

    def __enter__(self) -> Network:
        return self.create()

    def __exit__(self, *exc) -> None:
        self.remove()
