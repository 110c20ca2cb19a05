<?xml version="1.0" encoding="UTF-8" ?>
<!--
  physguide's default Fast DDS profile: traffic never leaves this machine.
  Shared memory (16 MiB segments, so 640x480 images cross processes in one
  piece) plus UDPv4 restricted to the loopback interface; the builtin
  transports are off. Selected automatically through
  FASTDDS_DEFAULT_PROFILES_FILE by every process physguide starts, unless the
  environment already names a profile. To talk to other machines, point
  FASTDDS_DEFAULT_PROFILES_FILE at your own profile and set
  ROS_AUTOMATIC_DISCOVERY_RANGE yourself (see README, "Networking").
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>physguide_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>physguide_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="physguide_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>physguide_shm</transport_id>
          <transport_id>physguide_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
