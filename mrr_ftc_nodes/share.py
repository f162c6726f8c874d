"""Where the package's shared files are, and names of config files looked up there.

* :func:`package_share`: ``share/mrr_ftc`` of the install -- through the ament index when
  ``AMENT_PREFIX_PATH`` is set (a sourced ROS workspace), else ``share/mrr_ftc`` of the prefix
  this package is installed in, or of ``sys.prefix`` (an activated venv alone sets no
  ``AMENT_PREFIX_PATH``), else the source tree;
* :func:`find_config`: a path as given, else a file under ``config/<folder>/`` of the share
  (``paper_sec5`` -> ``config/params/paper_sec5.yaml`` for a params file); the error names the
  folder it looked in;
* :func:`configure_dds`: the project's Fast DDS profile for the process.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from mrr_ftc_nodes import dds_profile

try:
    from ament_index_python.packages import get_package_share_directory
except ImportError:             # not a ROS install: the source tree's files are used
    get_package_share_directory = None

from mrr_ftc_nodes.core.schema import ConfigError

PACKAGE = "mrr_ftc"
DDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
SOURCE_TREE = Path(__file__).resolve().parent.parent


def package_share() -> Path:
    """share/mrr_ftc of the installed package, or the source tree when run from it."""
    if get_package_share_directory is not None and os.environ.get("AMENT_PREFIX_PATH"):
        try:
            return Path(get_package_share_directory(PACKAGE))
        except (LookupError, OSError, ValueError):
            pass
    here = Path(__file__).resolve().parents     # <prefix>/lib/pythonX.Y/site-packages/<pkg>/
    for prefix in ((here[4],) if len(here) > 4 else ()) + (Path(sys.prefix),):
        share = prefix / "share" / PACKAGE
        if (share / "package.xml").is_file():
            return share
    return SOURCE_TREE


def find_config(path: str | Path, folder: str) -> Path:
    """``path`` if it is a file, else the file of that name (``.yaml`` optional) under the
    share's ``config/`` or ``config/<folder>/``; ConfigError naming where it looked."""
    p = Path(path)
    if p.is_file():
        return p
    config = package_share() / "config"
    name = str(path)
    for candidate in (config / name, config / folder / name, config / folder / f"{name}.yaml"):
        if candidate.is_file():
            return candidate
    raise ConfigError(f"{path}: no such file (also looked for {name} and {name}.yaml in "
                      f"{config / folder})")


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
