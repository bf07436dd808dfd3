<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile for the topic-level tests: faster discovery announcements, so the first
     message between two processes does not wait ~3 s for the next announcement after a lost reply,
     and faster reliable heartbeats. It sets no transport and no locator: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (which the tests
     always set) still keeps discovery on loopback. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="snakeboard_tests" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>10</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <!-- Reliable repair within 50 ms instead of the default 3 s heartbeat: a sample dropped on its
       first delivery (CPU-starved reader) is resent before a test gives up waiting for it. -->
  <data_writer profile_name="snakeboard_tests_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
