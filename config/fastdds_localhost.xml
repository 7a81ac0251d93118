<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS (2.14, ROS 2 Jazzy) profile for single-machine use: every participant of a
  process that loads it talks over shared memory and over UDPv4 on 127.0.0.1 only, and
  opens no socket on another interface. `make demo`, the tests and .ci/run load it with
    FASTRTPS_DEFAULT_PROFILES_FILE=config/fastdds_localhost.xml   (read by Jazzy's Fast DDS 2.14)
    FASTDDS_DEFAULT_PROFILES_FILE=config/fastdds_localhost.xml    (the name from Fast DDS 3 on)
  Across machines, leave both unset (or point them at a profile of your own): docs/node.md,
  "Across machines".
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>loopback_udpv4</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>shared_memory</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ergorow_loopback_only" is_default_profile="true">
      <rtps>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>loopback_udpv4</transport_id>
          <transport_id>shared_memory</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
