<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for mrr_ftc processes WITHOUT shared memory for their traffic: the
  project's config/fastdds_profile.xml (50 ms heartbeats of reliable writers) plus a default
  participant whose user-traffic locator is UDPv4 on 127.0.0.1 only.

  Why not FASTDDS_BUILTIN_TRANSPORTS=UDPv4: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
  rmw_fastrtps (Jazzy) turns the builtin transports off and installs its own shared-memory +
  UDPv4 pair, so that variable (and any transport list in a profile) has no effect: the
  processes still map each other's /dev/shm/fastrtps_port* files and send through them
  (checked with /proc/<pid>/maps). A participant only listens on, and announces, the
  locators of its defaultUnicastLocatorList when that list is given; with only a UDPv4
  locator there no shared-memory port is created or used (the SHM transport stays
  registered but idle), and discovery goes over UDP as well.

  Use: FASTRTPS_DEFAULT_PROFILES_FILE=<this file> for every process (bench/bench_kill.py
  with its profile option; test/integration/test_kill_neighbours.py).

  Measured with bench/bench_kill.py (3 module processes, lockstep 1 kHz, SIGKILL + restart of
  one module every few seconds, 2-core machine shared with other work), at a moderate load
  (1-minute load average 3-4.5): HEALTHY neighbours reported lost 0 in 124 kills with this
  profile against 8 in 150 with shared memory (plus 2 in 30 clean SIGINT stops); restart ->
  re-attach median 0.8 s against 1.8 s; lockstep steps/s the same within the run-to-run
  spread (148/163 against 157/121). At load 6-7 starved Python processes lose their lease on
  either transport (8 in 60 kills here, 7 in 120 with shared memory).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="mrr_ftc_udp_participant" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator>
          <udpv4>
            <address>127.0.0.1</address>
          </udpv4>
        </locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
  <data_writer profile_name="mrr_ftc_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
