<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of every pneumatic_axis node (pneumatic_common.dds_profile sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file before rclpy.init, unless the user chose a
  Fast DDS profile). rmw_fastrtps starts each
  DataWriter from this default profile and then sets only the ROS QoS (history, depth,
  reliability, durability).

  heartbeatPeriod: a reliable reader that missed a sample delivers nothing after it until
  the gap is repaired, and it asks for the repair only when a HEARTBEAT of the writer comes
  (Fast DDS's default period: 3 s, longer than a trial). 100 ms bounds that wait
  (docs/interfaces.md, QoS). It is the writer's own setting: readers need nothing.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="pneumatic_axis_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
