<?xml version="1.0" encoding="UTF-8" ?>
<!-- topo_spn's default Fast DDS participant profile (topo_spn/ros/discovery.py): every
     participant announces itself every 0.25 s instead of every 3 s, so a node that starts
     late (a restarted spn_inference, RViz) finds a latched publisher within a fraction of
     a second instead of after up to 3 s. Everything else stays Fast DDS's default. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="topo_spn_discovery" is_default_profile="true">
    <rtps>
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
