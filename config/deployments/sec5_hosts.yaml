# Section V with one computer per module: the sim_bridge (the robot's plant) on host "sim",
# each joint module on a host of its own, all on the project's test subnet. `mrr deploy
# sec5_hosts` runs it in network namespaces of this machine (root only); on a real robot the
# same fields say which computer runs what (README, "Deploying on a robot").
scenario: paper_sec5          # default scenario (`--scenario` overrides it)
subnet: 10.231.0.0/24
discovery: static_peers       # static_peers (LOCALHOST + ROS_STATIC_PEERS) | subnet (multicast)
hosts:
  sim: {address: 10.231.0.10, runs: [sim_bridge]}
  j1: {address: 10.231.0.11, runs: [m1]}
  j2: {address: 10.231.0.12, runs: [m2]}
  j3: {address: 10.231.0.13, runs: [m3]}
