<?xml version="1.0" encoding="UTF-8" ?>
<!-- The launcher's Fast DDS profile (vbs_bringup.dds_transport): UDPv4 only, no shared
     memory, so a node killed with SIGKILL leaves nothing in /dev/shm for later processes to
     trip over. The default participant profile of every process the launcher starts. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>vbs_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="vbs_udp" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>vbs_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
