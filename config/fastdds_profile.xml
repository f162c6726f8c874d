<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of every mrr_ftc process (loaded by mrr_ftc_nodes/protocol.py through
  FASTRTPS_DEFAULT_PROFILES_FILE unless the user already set one). ROS QoS settings still
  apply on top; only what ROS QoS cannot express is set here.

  Reliable writers send a heartbeat every 50 ms instead of Fast DDS's default 3 s. A reader
  that a writer has matched before the reader's own side matched the writer (a node started
  or restarted next to running ones) misses the first samples until the next heartbeat makes
  it ask for them: with the default, a lockstep bridge started under running modules lost
  its first 3 s (6 steps timed out, measured), with 50 ms it does not.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="mrr_ftc_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
