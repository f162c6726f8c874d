"""Where the package's shared files are: share/mrr_ftc of the install, or the source tree."""
from __future__ import annotations

import os
from pathlib import Path

from mrr_ftc_nodes import dds_profile

try:
    from ament_index_python.packages import get_package_share_directory
except ImportError:             # not a ROS install: the source tree's files are used
    get_package_share_directory = None

DDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def package_share() -> Path:
    """share/mrr_ftc of the installed package, or the source tree when run from it."""
    if get_package_share_directory is not None:
        try:
            return Path(get_package_share_directory("mrr_ftc"))
        except (LookupError, OSError, ValueError):
            pass
    return Path(__file__).resolve().parent.parent


def configure_dds() -> str | None:
    """Use the project's Fast DDS profile (config/fastdds_profile.xml: 50 ms heartbeats of
    reliable writers, UDPv4 on 127.0.0.1) unless the user set a profile file; with
    ``MRR_DDS_ADDRESS`` set (a host of its own, :mod:`mrr_ftc_nodes.dds_profile`) the same
    profile on that address. Call before the first node of the process. Children started
    afterwards inherit it. Returns the profile in use, if any."""
    for name in DDS_PROFILE_VARIABLES:
        if os.environ.get(name):
            return os.environ[name]
    profile = package_share() / "config" / "fastdds_profile.xml"
    if not profile.is_file():
        return None
    address = os.environ.get(dds_profile.ADDRESS_VARIABLE)
    if address:
        profile = dds_profile.write_host_profile(profile, address)
    os.environ[DDS_PROFILE_VARIABLES[0]] = str(profile)
    return str(profile)
