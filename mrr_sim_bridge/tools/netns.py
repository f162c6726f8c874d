"""Hosts of a deployment as Linux network namespaces on this machine (root only).

:class:`Network` (a context manager) makes one namespace per host, ``mrrnet-<pid>-<host>``,
and a switch namespace ``mrrnet-<pid>-switch`` holding a Linux bridge device ``mrrnet-br``;
each host has one interface ``mrrnet0`` with its address, the other end of its veth pair is
the bridge port ``mrrnet-p<i>`` in the switch, and (``static_arp``) a permanent neighbour
entry of every other host. Nothing is added to the caller's namespace
but the namespace names themselves, so no packet can reach any other address. A partition
is :meth:`Network.set_link` (the host's switch port down: the cable pulled, the host's own
interface keeps its address). Leaving the context deletes every namespace (which removes
their devices); namespaces of a deployment whose process is gone (SIGKILLed) are removed by
:func:`remove_stale` at the next start.

Only the ``ip`` command is used (iproute2).
"""
from __future__ import annotations

import contextlib
import os
import re
import subprocess
from collections.abc import Mapping

PREFIX = "mrrnet-"
SWITCH = "switch"
BRIDGE_DEVICE = "mrrnet-br"
HOST_DEVICE = "mrrnet0"
_OURS = re.compile(rf"^{re.escape(PREFIX)}(\d+)-")


class NetnsError(RuntimeError):
    """An ``ip`` command failed (the message has its output)."""


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    run = subprocess.run(["ip", *args], capture_output=True, text=True, check=False)
    if check and run.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)}: {(run.stderr or run.stdout).strip()}")
    return run


def namespaces() -> list[str]:
    """Names of every network namespace (``ip netns list``)."""
    out = ip("netns", "list", check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def can_create() -> str:
    """'' if this process can create network namespaces, else the reason."""
    if os.geteuid() != 0:
        return "network namespaces need root (run as root, e.g. with sudo)"
    probe = f"{PREFIX}{os.getpid()}-probe"
    try:
        ip("netns", "add", probe)
    except (NetnsError, OSError) as exc:
        return f"cannot create a network namespace: {exc}"
    ip("netns", "del", probe, check=False)
    return ""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale() -> list[str]:
    """Delete the ``mrrnet-<pid>-*`` namespaces whose deploying process no longer runs."""
    removed = []
    for name in namespaces():
        match = _OURS.match(name)
        if match and int(match.group(1)) != os.getpid() and not _alive(int(match.group(1))):
            ip("netns", "del", name, check=False)
            removed.append(name)
    return removed


class Network:
    """The namespaces and links of ``hosts`` (host name -> address), ``prefix_len`` of the
    subnet; see the module docstring. ``names[host]`` is the host's namespace.

    ``static_arp``: every host gets a permanent neighbour (ARP) entry of every other host.
    A link going down flushes the kernel's dynamic entries of that interface; packets to a
    peer then wait in the neighbour queue, which fills the socket's send buffer, and Fast
    DDS's blocking UDP send stalls the writing thread: measured with the bridge's link cut,
    the bridge stalled for about 1 s and never noticed the modules lost. Permanent entries
    (on a robot: static ARP entries, ``ip neigh replace ... nud permanent``) are not flushed."""

    def __init__(self, hosts: Mapping[str, str], prefix_len: int, tag: str | None = None,
                 static_arp: bool = True):
        self.hosts = dict(hosts)
        self.static_arp = static_arp
        self.prefix_len = int(prefix_len)
        tag = str(os.getpid()) if tag is None else tag
        self.switch = f"{PREFIX}{tag}-{SWITCH}"
        self.names = {h: f"{PREFIX}{tag}-{h}" for h in self.hosts}
        self.ports = {h: f"{PREFIX}p{i}" for i, h in enumerate(self.hosts)}
        self._made: list[str] = []

    def __enter__(self) -> Network:
        try:
            self._create()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _add_netns(self, name: str) -> None:
        ip("netns", "add", name)
        self._made.append(name)
        ip("-n", name, "link", "set", "lo", "up")

    def _create(self) -> None:
        self._add_netns(self.switch)
        ip("-n", self.switch, "link", "add", BRIDGE_DEVICE, "type", "bridge")
        ip("-n", self.switch, "link", "set", BRIDGE_DEVICE, "up")
        for host, address in self.hosts.items():
            ns, port = self.names[host], self.ports[host]
            self._add_netns(ns)
            ip("-n", self.switch, "link", "add", port, "type", "veth", "peer", "name",
               HOST_DEVICE, "netns", ns)
            ip("-n", self.switch, "link", "set", port, "master", BRIDGE_DEVICE)
            ip("-n", self.switch, "link", "set", port, "up")
            ip("-n", ns, "addr", "add", f"{address}/{self.prefix_len}", "dev", HOST_DEVICE)
            ip("-n", ns, "link", "set", HOST_DEVICE, "up")
            # multicast (SUBNET discovery) leaves through the host's one interface
            ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", HOST_DEVICE)
        if self.static_arp:
            macs = {h: ip("netns", "exec", self.names[h], "cat",
                          f"/sys/class/net/{HOST_DEVICE}/address").stdout.strip()
                    for h in self.hosts}
            for host in self.hosts:
                for other, address in self.hosts.items():
                    if other != host:
                        ip("-n", self.names[host], "neigh", "replace", address, "lladdr",
                           macs[other], "dev", HOST_DEVICE, "nud", "permanent")

    def set_link(self, host: str, up: bool) -> None:
        """The host's switch port up or down (a partition of that host)."""
        ip("-n", self.switch, "link", "set", self.ports[host], "up" if up else "down")

    def link_stats(self, host: str) -> dict[str, int]:
        """Packet and byte counters of the host's interface (``rx_packets``, ``tx_bytes``…)."""
        base = f"/sys/class/net/{HOST_DEVICE}/statistics"
        keys = ("rx_packets", "tx_packets", "rx_bytes", "tx_bytes")
        out = ip("netns", "exec", self.names[host], "cat",
                 *(f"{base}/{k}" for k in keys)).stdout.split()
        return dict(zip(keys, map(int, out), strict=True))

    def exec_prefix(self, host: str) -> list[str]:
        """Command prefix that runs a program in the host's namespace."""
        return ["ip", "netns", "exec", self.names[host]]

    def close(self) -> None:
        """Delete every namespace made (their devices go with them); idempotent."""
        while self._made:
            name = self._made.pop()
            with contextlib.suppress(NetnsError, OSError):
                ip("netns", "del", name)
