"""Deployment descriptions: the shipped file, refusals naming the field and the rule, the
environment of each host, the per-host Fast DDS profile, and ``mrr deploy`` without root."""
from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mrr_ftc_nodes import dds_profile
from mrr_ftc_nodes.core.params import ConfigError
from mrr_sim_bridge.tools import cli, deploy, deployment, netns

ROOT = Path(__file__).resolve().parents[2]
GOOD = {"subnet": "10.231.0.0/24", "discovery": "static_peers",
        "hosts": {"sim": {"address": "10.231.0.10", "runs": ["sim_bridge"]},
                  "j1": {"address": "10.231.0.11", "runs": ["m1"]},
                  "j2": {"address": "10.231.0.12", "runs": ["m2", "m3"]}}}


def changed(path: str, value):
    raw = copy.deepcopy(GOOD)
    *parents, last = path.split(".")
    target = raw
    for p in parents:
        target = target[p]
    target[last] = value
    return raw


def test_the_shipped_deployment_places_each_module_of_section_v_on_its_own_host():
    dep = deployment.load(str(ROOT / "config/deployments/sec5_hosts.yaml"))
    assert dep.bridge_host.name == "sim"
    assert {m: h.name for m, h in dep.modules.items()} == {"m1": "j1", "m2": "j2", "m3": "j3"}
    dep.check_scenario(("m1", "m2", "m3"))


@pytest.mark.parametrize("raw, message", [
    (changed("subnet", "10.231.0.1/24"), "subnet: must be an IPv4 subnet"),
    (changed("subnet", "10.231.0.0/31"), "subnet: prefix length must be in [8, 30], got 31"),
    (changed("discovery", "magic"), "discovery: 'magic' is not one of"),
    (changed("domain_id", 300), "domain_id: 300 is greater than the maximum of 101"),
    (changed("hosts.j1.address", "10.232.0.11"),
     "hosts.j1.address: must be a host address of the subnet 10.231.0.0/24 "
     "(10.231.0.1..10.231.0.254), got 10.232.0.11"),
    (changed("hosts.j1.address", "10.231.0.255"), "hosts.j1.address: must be a host address"),
    (changed("hosts.j1.address", "10.231.0.10"),
     "hosts.j1.address: 10.231.0.10 is also the address of host sim"),
    (changed("hosts.j1.address", "ten"), "hosts.j1.address: must be an IPv4 address"),
    (changed("hosts.j1.runs", []), "hosts.j1.runs: [] should be non-empty"),
    (changed("hosts.j1.runs", ["M-1"]), "hosts.j1.runs: 'M-1' is neither sim_bridge nor a "
                                        "module name"),
    (changed("hosts.j1.runs", ["m2"]), "hosts.j2.runs: m2 runs on host j1 already"),
    (changed("hosts.j1.runs", ["sim_bridge"]), "hosts: exactly one host must run sim_bridge, "
                                               "found 2 (sim, j1)"),
    (changed("hosts.j1.port", 5), "hosts.j1: Additional properties are not allowed"),
    (changed("hosts.switch", {"address": "10.231.0.20", "runs": ["m9"]}),
     "hosts.switch: the host names switch, probe are reserved"),
    (changed("hosts.Bad_Name", {"address": "10.231.0.20", "runs": ["m9"]}),
     "hosts: 'Bad_Name' does not match"),
])
def test_a_bad_deployment_is_refused_naming_the_field_and_the_rule(raw, message):
    with pytest.raises(ConfigError) as err:
        deployment.from_dict(raw)
    assert message in str(err.value)


def test_the_scenario_must_match_the_modules_placed():
    dep = deployment.from_dict(GOOD)
    with pytest.raises(ConfigError, match=r"hosts: no host runs m4 of the scenario"):
        dep.check_scenario(("m1", "m2", "m3", "m4"))
    with pytest.raises(ConfigError, match=r"hosts.j2.runs: 'm3' is not a module of"):
        dep.check_scenario(("m1", "m2"))


def test_each_host_gets_its_address_and_the_other_hosts_as_static_peers():
    dep = deployment.from_dict(GOOD)
    env = dep.host_environment(dep.host("j1"), 42)
    assert env == {"ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                   "MRR_DDS_ADDRESS": "10.231.0.11",
                   "ROS_STATIC_PEERS": "10.231.0.10;10.231.0.12"}
    subnet = deployment.from_dict(changed("discovery", "subnet"))
    assert subnet.host_environment(subnet.host("j1"), 42) == {
        "ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
        "MRR_DDS_ADDRESS": "10.231.0.11"}


def test_the_host_profile_is_the_shipped_one_on_the_host_address(tmp_path):
    shipped = ROOT / "config/fastdds_profile.xml"
    path = dds_profile.write_host_profile(shipped, "10.231.0.11", tmp_path)
    ns = {"p": dds_profile.NS}
    ours, theirs = ET.parse(path).getroot(), ET.parse(shipped).getroot()
    assert [a.text for a in ours.findall(".//p:udpv4/p:address", ns)] == ["10.231.0.11"]
    assert [a.text for a in theirs.findall(".//p:udpv4/p:address", ns)] == ["127.0.0.1"]
    beat = ".//p:heartbeatPeriod/p:nanosec"
    assert ours.find(beat, ns).text == theirs.find(beat, ns).text == "50000000"
    with pytest.raises(ConfigError, match="MRR_DDS_ADDRESS: must be an IPv4 address"):
        dds_profile.write_host_profile(shipped, "10.231.0", tmp_path)
    with pytest.raises(ConfigError, match="must be a unicast address"):
        dds_profile.check_address("239.255.0.1")


def test_partition_option_is_checked():
    assert deploy.parse_partition("j3@1.5+0.5") == ("j3", 1.5, 0.5)
    for bad in ("j3", "j3@1", "j3@x+1", "j3@1+0", "@1+1", "j3@1+61"):
        with pytest.raises(ConfigError, match="expected HOST@AT\\+FOR"):
            deploy.parse_partition(bad)


def test_mrr_deploy_refuses_without_root_in_one_line(monkeypatch, capsys):
    monkeypatch.setattr(netns.os, "geteuid", lambda: 1000)
    assert netns.can_create() == "network namespaces need root (run as root, e.g. with sudo)"
    assert cli.main(["deploy", str(ROOT / "config/deployments/sec5_hosts.yaml"),
                     "--out", "/nonexistent/never-written"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["mrr: error: mrr deploy: network namespaces need root (run as root, "
                   "e.g. with sudo)"]
