"""Deployment descriptions (``config/deployments/*.yaml``): which process runs on which host,
the hosts' addresses and how their DDS participants find each other.

    scenario: paper_sec5            # optional default scenario
    subnet: 10.231.0.0/24           # every address lies in it
    discovery: static_peers         # or subnet
    domain_id: 42                   # optional ROS_DOMAIN_ID (default: the caller's)
    static_arp: true                # permanent ARP entries of the other hosts (default)
    hosts:
      sim: {address: 10.231.0.10, runs: [sim_bridge]}
      j1: {address: 10.231.0.11, runs: [m1]}

:func:`load` validates a file (JSON Schema, then the rules across fields) and raises
ConfigError naming the field and the allowed values; :meth:`Deployment.check_scenario`
checks it against a scenario's modules. :meth:`Deployment.host_environment` is what each
host's processes get: ``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE``
(``static_peers``: LOCALHOST, with ``ROS_STATIC_PEERS`` = the other hosts' addresses;
``subnet``: SUBNET, multicast discovery) and ``MRR_DDS_ADDRESS`` (the host's own address in
the Fast DDS profile, :mod:`mrr_ftc_nodes.dds_profile`). No shared memory between hosts: the
profile allows UDPv4 only.
"""
from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import yaml

from mrr_ftc_nodes.core.names import MODULE_NAME, MODULE_NAME_PATTERN
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.dds_profile import ADDRESS_VARIABLE
from mrr_ftc_nodes.share import package_share

BRIDGE = "sim_bridge"
DISCOVERY = {"static_peers": "LOCALHOST", "subnet": "SUBNET"}
HOST_NAME = r"^[a-z][a-z0-9]{0,7}$"      # part of the namespace name mrrnet-<pid>-<host>
RESERVED_HOSTS = ("switch", "probe")
MAX_HOSTS = 32
DOMAIN_RANGE = (0, 101)

SCHEMA: dict[str, Any] = {
    "type": "object",
    "additionalProperties": False,
    "required": ["subnet", "hosts"],
    "properties": {
        "scenario": {"type": "string", "minLength": 1,
                     "description": "default scenario: a path or a name under config/"},
        "subnet": {"type": "string", "description": "IPv4 subnet of the hosts, e.g. "
                   "10.231.0.0/24 (prefix length 8..30)"},
        "discovery": {"enum": list(DISCOVERY), "description": "static_peers: "
                      "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_STATIC_PEERS = the "
                      "other hosts; subnet: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET"},
        "static_arp": {"type": "boolean", "description": "permanent ARP entries of every "
                       "other host (default true): a link down then does not stall Fast DDS's "
                       "blocking sends (see mrr_sim_bridge/tools/netns.py)"},
        "domain_id": {"type": "integer", "minimum": DOMAIN_RANGE[0],
                      "maximum": DOMAIN_RANGE[1], "description": "ROS_DOMAIN_ID"},
        "hosts": {
            "type": "object", "minProperties": 1, "maxProperties": MAX_HOSTS,
            "propertyNames": {"pattern": HOST_NAME},
            "description": f"1..{MAX_HOSTS} hosts, names of 1..8 lower-case letters and "
                           "digits, starting with a letter",
            "additionalProperties": {
                "type": "object", "additionalProperties": False,
                "required": ["address", "runs"],
                "properties": {
                    "address": {"type": "string", "description": "the host's IPv4 address"},
                    "runs": {"type": "array", "minItems": 1, "uniqueItems": True,
                             "items": {"type": "string"},
                             "description": f"'{BRIDGE}' and/or module names"},
                },
            },
        },
    },
}


@dataclass(frozen=True)
class Host:
    name: str
    address: str
    runs: tuple[str, ...]


@dataclass(frozen=True)
class Deployment:
    """A validated deployment description (see the module docstring)."""

    name: str
    subnet: ipaddress.IPv4Network
    discovery: str
    hosts: tuple[Host, ...]
    scenario: str | None = None
    domain_id: int | None = None
    static_arp: bool = True

    @property
    def bridge_host(self) -> Host:
        return next(h for h in self.hosts if BRIDGE in h.runs)

    @property
    def modules(self) -> dict[str, Host]:
        """Module name -> the host that runs it."""
        return {m: h for h in self.hosts for m in h.runs if m != BRIDGE}

    def host(self, name: str) -> Host:
        for h in self.hosts:
            if h.name == name:
                return h
        raise ConfigError(f"host: must be one of {', '.join(h.name for h in self.hosts)}, "
                          f"got {name!r}")

    def check_scenario(self, names: tuple[str, ...], scenario: str = "the scenario") -> None:
        """Every module of the scenario runs on exactly one host and no host runs another."""
        placed = self.modules
        unknown = sorted(set(placed) - set(names))
        if unknown:
            raise ConfigError(f"hosts.{placed[unknown[0]].name}.runs: {unknown[0]!r} is not a "
                              f"module of {scenario} (modules: {', '.join(names)})")
        missing = [m for m in names if m not in placed]
        if missing:
            raise ConfigError(f"hosts: no host runs {', '.join(missing)} of {scenario}; add "
                              "each to the runs of one host")

    def host_environment(self, host: Host, domain_id: int) -> dict[str, str]:
        """The ROS/DDS variables of every process on ``host``; a deployment of one host
        keeps every process on loopback (the shipped profile, LOCALHOST), as without it."""
        if len(self.hosts) == 1:
            return {"ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        env = {"ROS_DOMAIN_ID": str(domain_id),
               "ROS_AUTOMATIC_DISCOVERY_RANGE": DISCOVERY[self.discovery],
               ADDRESS_VARIABLE: host.address}
        if self.discovery == "static_peers" and len(self.hosts) > 1:
            env["ROS_STATIC_PEERS"] = ";".join(h.address for h in self.hosts if h is not host)
        return env


def _path(error: jsonschema.ValidationError) -> str:
    return ".".join(str(p) for p in error.absolute_path) or "(top level)"


def from_dict(raw: Any, name: str = "deployment") -> Deployment:
    """Validate ``raw`` (the file's mapping) and build the Deployment; ConfigError on the
    first violation, with the field path and the rule."""
    validator = jsonschema.Draft202012Validator(SCHEMA)
    errors = sorted(validator.iter_errors(raw), key=lambda e: list(map(str, e.absolute_path)))
    if errors:
        error = errors[0]
        desc = error.schema.get("description") if isinstance(error.schema, dict) else None
        raise ConfigError(f"{_path(error)}: {error.message}" + (f" ({desc})" if desc else ""))
    try:
        subnet = ipaddress.IPv4Network(raw["subnet"], strict=True)
    except ValueError as exc:
        raise ConfigError(f"subnet: must be an IPv4 subnet such as 10.231.0.0/24, got "
                          f"{raw['subnet']!r} ({exc})") from None
    if not 8 <= subnet.prefixlen <= 30:
        raise ConfigError(f"subnet: prefix length must be in [8, 30], got {subnet.prefixlen}")
    hosts, seen, bridges = [], {}, []
    for host_name, entry in raw["hosts"].items():
        field = f"hosts.{host_name}"
        if host_name in RESERVED_HOSTS:
            raise ConfigError(f"{field}: the host names {', '.join(RESERVED_HOSTS)} are "
                              "reserved")
        try:
            address = ipaddress.IPv4Address(entry["address"])
        except ValueError:
            raise ConfigError(f"{field}.address: must be an IPv4 address, got "
                              f"{entry['address']!r}") from None
        if address not in subnet or address in (subnet.network_address,
                                                subnet.broadcast_address):
            raise ConfigError(f"{field}.address: must be a host address of the subnet {subnet} "
                              f"({subnet.network_address + 1}..{subnet.broadcast_address - 1}),"
                              f" got {address}")
        if str(address) in seen:
            raise ConfigError(f"{field}.address: {address} is also the address of host "
                              f"{seen[str(address)]}; each host needs its own")
        seen[str(address)] = host_name
        for item in entry["runs"]:
            if item == BRIDGE:
                bridges.append(host_name)
                continue
            if not MODULE_NAME.match(item):
                raise ConfigError(f"{field}.runs: {item!r} is neither {BRIDGE} nor a module "
                                  f"name (pattern {MODULE_NAME_PATTERN})")
        hosts.append(Host(host_name, str(address), tuple(entry["runs"])))
    if len(bridges) != 1:
        raise ConfigError(f"hosts: exactly one host must run {BRIDGE}, found "
                          f"{len(bridges)} ({', '.join(bridges) or 'none'})")
    placed: dict[str, str] = {}
    for host in hosts:
        for module in host.runs:
            if module in placed and module != BRIDGE:
                raise ConfigError(f"hosts.{host.name}.runs: {module} runs on host "
                                  f"{placed[module]} already; a module runs on one host")
            placed[module] = host.name
    if not any(m != BRIDGE for h in hosts for m in h.runs):
        raise ConfigError("hosts: no host runs a module")
    return Deployment(name=name, subnet=subnet, discovery=raw.get("discovery", "static_peers"),
                      hosts=tuple(hosts), scenario=raw.get("scenario"),
                      domain_id=raw.get("domain_id"), static_arp=raw.get("static_arp", True))


def resolve(path: str) -> Path:
    """A path as given, else a file under the package's config/deployments/."""
    p = Path(path)
    if p.is_file():
        return p
    folder = package_share() / "config" / "deployments"
    for candidate in (folder / path, folder / f"{path}.yaml"):
        if candidate.is_file():
            return candidate
    raise ConfigError(f"{path}: no such deployment file (also looked in {folder})")


def load(path: str) -> Deployment:
    file = resolve(path)
    try:
        raw = yaml.safe_load(file.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{file}: cannot read the deployment ({exc})") from None
    return from_dict(raw, file.stem)
