"""The Fast DDS profile of a process on a host of its own: the shipped profile
(``config/fastdds_profile.xml``: UDPv4 only, no shared memory, 50 ms heartbeats) with the
host's address in place of 127.0.0.1.

On loopback every process uses the shipped file as it is. On a robot with one computer per
module each process must listen on, and announce, its own computer's address: set
``MRR_DDS_ADDRESS=<that address>`` and :func:`mrr_ftc_nodes.share.configure_dds` writes the
profile of :func:`host_profile_text` to a file and uses it (unless a profile file is set).
"""
from __future__ import annotations

import ipaddress
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from mrr_ftc_nodes.core.params import ConfigError

ADDRESS_VARIABLE = "MRR_DDS_ADDRESS"
NS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"


def check_address(value: str, field: str = ADDRESS_VARIABLE) -> str:
    """``value`` as a unicast IPv4 address, or ConfigError naming ``field``."""
    try:
        address = ipaddress.IPv4Address(str(value).strip())
    except ValueError:
        raise ConfigError(f"{field}: must be an IPv4 address such as 10.231.0.11, got "
                          f"{value!r}") from None
    if address.is_multicast or address.is_unspecified or str(address) == "255.255.255.255":
        raise ConfigError(f"{field}: must be a unicast address of this host, got {address}")
    return str(address)


def host_profile_text(shipped: Path, address: str) -> str:
    """The shipped profile ``shipped`` with every UDPv4 locator address set to ``address``."""
    address = check_address(address)
    ET.register_namespace("", NS)
    tree = ET.parse(shipped)
    found = tree.getroot().findall(f".//{{{NS}}}udpv4/{{{NS}}}address")
    if not found:
        raise ConfigError(f"{shipped}: no UDPv4 locator address to replace")
    for element in found:
        element.text = address
    return ET.tostring(tree.getroot(), encoding="unicode", xml_declaration=True) + "\n"


def write_host_profile(shipped: Path, address: str, folder: Path | None = None) -> Path:
    """:func:`host_profile_text` written (atomically) as ``mrr_ftc_fastdds_<address>.xml`` in
    ``folder`` (default: the temporary folder); returns the path."""
    folder = Path(tempfile.gettempdir()) if folder is None else Path(folder)
    text = host_profile_text(shipped, address)
    path = folder / f"mrr_ftc_fastdds_{check_address(address)}.xml"
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)
    return path
