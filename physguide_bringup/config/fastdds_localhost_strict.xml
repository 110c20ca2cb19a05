<?xml version="1.0" encoding="UTF-8" ?>
<!--
  physguide's strict loopback profile (optional; the default is fastdds_localhost.xml): no
  socket outside loopback, not even the two send-only UDP sockets that rmw_fastrtps' own UDPv4
  transport gets in LOCALHOST mode (see README, "Networking").

  How: rmw_fastrtps appends a default UDPv4 transport (65500-byte messages) to the transports of
  this profile. With builtinTransports max_msg_size 65000 the participant's largest unfragmented
  message is 65000 bytes, so Fast DDS refuses to register that transport (and, with
  sockets_size 1024, the builtin ones LARGE_DATA would add). Our own transports stay: shared
  memory and UDPv4 on 127.0.0.1 with messages of at most 65000 bytes.

  Costs: eight Fast DDS error lines per process at start ("User transport failed to register",
  "maxMessageSize cannot be greater than 65000"); a TCP listener on 0.0.0.0 for about a
  millisecond while Fast DDS builds and rejects the TCPv4 transport. Checked with Fast DDS 3.2.2
  (the ROS 2 Kilted wheels); check again when they change. Use with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST only.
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
        <maxMessageSize>65000</maxMessageSize>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="physguide_localhost_strict" is_default_profile="true">
      <rtps>
        <builtinTransports max_msg_size="65000" sockets_size="1024">LARGE_DATA</builtinTransports>
        <userTransports>
          <transport_id>physguide_shm</transport_id>
          <transport_id>physguide_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
      </rtps>
    </participant>
  </profiles>
</dds>
