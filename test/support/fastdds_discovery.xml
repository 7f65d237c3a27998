<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of the test suite's rclpy processes (test/conftest.py names it in
     FASTRTPS_DEFAULT_PROFILES_FILE unless it is set).  Only the participant announcement period
     differs from the default: every 0.5 s instead of 3 s.  A participant started while others
     exist misses their first announcements often enough (measured: first message after 0.6 s
     or after 3.4 s) that a node process of a test waited 3 s for discovery; with 0.5 s the
     miss costs at most that.  Discovery stays as ROS sets it (ROS_AUTOMATIC_DISCOVERY_RANGE). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="csmc_test_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
