<?xml version="1.0" encoding="UTF-8"?>
<!--
  rbla_ros's default Fast DDS profile: UDPv4 on the loopback interface only, no shared memory,
  no multicast.  Used with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, under which rmw_fastrtps
  (jazzy) leaves the transports to this profile.  Under LOCALHOST it would append its own
  shared-memory transport, whose port health check can sleep 333 ms holding the participant's
  send lock (docs/timing.md).  docs/running.md says how to use it with `ros2 run`, and what a
  multi-host rig changes.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>rbla_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaces>
          <allowlist>
            <interface name="lo"/>
          </allowlist>
        </interfaces>
        <!-- Unicast discovery probes this many participant ports per domain (rmw uses 32
             under LOCALHOST): at most 32 participants of one domain on this host meet. -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="rbla_udp_loopback_participant" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>rbla_udp_loopback</transport_id>
        </userTransports>
        <defaultUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </defaultUnicastLocatorList>
        <builtin>
          <!-- Set both, so that Fast DDS adds none of its default multicast locators. -->
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
    <!-- A reliable writer asks its readers to acknowledge on each heartbeat, every 3 s by
         default: a node that waited for its last messages to be acknowledged before it exited
         (wait_for_all_acked) waited up to that long, and a lost sample was repaired as late.
         Every 50 ms instead: a few small packets a second on loopback. -->
    <data_writer profile_name="rbla_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
