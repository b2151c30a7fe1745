<?xml version="1.0" encoding="UTF-8" ?>
<!-- spn_inference's Fast DDS participant when discovery is kept on this host
     (topo_spn/ros/discovery.py, use_udp_transport): what rmw_fastrtps does for
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (no multicast, this host's 127.0.0.1 as the
     initial peer, 32 participants' ports tried), over fastdds_udp.xml's transport (UDPv4
     alone, 4 MB socket buffers) instead of the shared-memory transport rmw adds there. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>topo_spn_udp_localhost</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="topo_spn_localhost_udp" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>topo_spn_udp_localhost</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4/>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
