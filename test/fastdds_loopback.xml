<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile for the topic-level tests: only faster discovery announcements, so the first
     message between two processes does not wait ~3 s for the next announcement after a lost reply.
     It sets no transport and no locator: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (which the tests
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
</profiles>
