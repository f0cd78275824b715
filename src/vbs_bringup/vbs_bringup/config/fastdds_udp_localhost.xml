<?xml version="1.0" encoding="UTF-8" ?>
<!-- The launcher's Fast DDS profile when ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
     (vbs_bringup.dds_transport): UDPv4 on the loopback interface only, no shared memory.
     rmw_fastrtps adds a shared-memory transport of its own for the LOCALHOST range, so the
     launcher gives its processes the SUBNET range with this profile instead: the same reach
     (this host), and nothing left in /dev/shm by a killed process. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>vbs_udp_localhost</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="vbs_udp_localhost" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>vbs_udp_localhost</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
