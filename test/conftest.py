"""Test-wide settings: DDS stays on loopback, and each test run gets its own ROS domain.

The Makefile exports these already; this keeps a bare `pytest` run just as safe.
"""
import os

from mrr_ftc_nodes.share import configure_dds

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
configure_dds()      # the project's Fast DDS profile, as the node mains use it
