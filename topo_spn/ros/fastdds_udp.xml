<?xml version="1.0" encoding="UTF-8" ?>
<!-- spn_inference's Fast DDS participant (topo_spn/ros/discovery.py, use_udp_transport):
     Fast DDS's default discovery over UDPv4 alone, without the shared-memory transport. A
     participant that replaces one killed with SIGKILL reuses its shared-memory port and then
     waits 2-4 s for latched data. The socket buffers are 4 MB (the kernel caps them at
     net.core.rmem_max / wmem_max): with the system's 208 kB a 9,580-place map took 27-33 ms
     instead of 10 ms to arrive. Participants announce themselves every 0.25 s, as in
     fastdds_discovery.xml. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>topo_spn_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="topo_spn_udp" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>topo_spn_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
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
