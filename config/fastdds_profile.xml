<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of every mrr_ftc process (loaded by mrr_ftc_nodes/share.py through
  FASTRTPS_DEFAULT_PROFILES_FILE unless the user already set one). ROS QoS settings still
  apply on top; only what ROS QoS cannot express is set here.

  1. User traffic over UDPv4 on loopback, no shared memory. A SIGKILLed peer on Fast DDS's
     shared-memory transport can stall the traffic of the other processes
     (eProsima/Fast-DDS#5469, #6535): with it, healthy neighbours of a killed module were
     reported lost (8 in 150 kills, bench/bench_kill.py), with this profile 0 in 124; a
     restarted module was re-attached sooner too (median 0.8 s against 1.8 s).
     FASTDDS_BUILTIN_TRANSPORTS=UDPv4 does not do it: with ROS_AUTOMATIC_DISCOVERY_RANGE set,
     rmw_fastrtps (Jazzy) installs its own shared-memory + UDPv4 pair and ignores the
     variable (the processes still mapped each other's /dev/shm/fastrtps_port* files). A
     participant listens on, and announces, only the locators of its
     defaultUnicastLocatorList when one is given: with only a UDPv4 locator on 127.0.0.1 no
     shared-memory port is created or used. For modules on separate hosts replace the
     address (or set your own profile file).
  2. Reliable writers send a heartbeat every 50 ms instead of Fast DDS's default 3 s. A
     reader that a writer has matched before the reader's own side matched the writer (a
     node started or restarted next to running ones) misses the first samples until the
     next heartbeat makes it ask for them: with the default, a lockstep bridge started under
     running modules lost its first 3 s (6 steps timed out, measured), with 50 ms it does
     not.
  3. Participants announce themselves every 250 ms instead of Fast DDS's 3 s. A new process
     (`mrr node list`, a restarted module) was otherwise often found only at the next
     periodic announcement: a fresh node saw a running /mrr/sim_bridge after 0.8-3.5 s
     (7 tries), with this 0.02-0.14 s (5 tries). The lease (how long a silent participant
     is kept) stays Fast DDS's default.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="mrr_ftc_udp_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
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
