<?xml version="1.0" encoding="UTF-8" ?>
<!--
  softfd across hosts where multicast is blocked (docs/deployment.md): Fast DDS participants discover
  each other by unicast to a fixed list of hosts, over UDPv4 only.

  Use it on every host of the system, with the same list:
      export FASTRTPS_DEFAULT_PROFILES_FILE=/path/to/fastdds_unicast.xml   # Fast DDS 2.x (ROS 2 Jazzy)
      export FASTDDS_DEFAULT_PROFILES_FILE=$FASTRTPS_DEFAULT_PROFILES_FILE  # Fast DDS 3.x (later distros)
      export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT   # let this file, not rmw, set discovery
  Edit the three addresses below to the mocap PC, the robot PC and the monitoring PC (one <locator> per
  host; add hosts as needed). The multi-host system test (softfd_monitor/test/test_multi_host.py) runs
  this file with its addresses replaced by those of its network namespaces.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>softfd_udpv4</transport_id>
        <type>UDPv4</type>
        <!-- each host runs several nodes, one participant each: announce to the first 32 participant
             ports of every peer (Fast DDS's default of 4 misses the fifth node of a host) -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="softfd_unicast_discovery" is_default_profile="true">
      <rtps>
        <!-- UDPv4 only: no shared-memory transport, so two nodes on one host also talk over the network
             stack, as the test checks; drop these two elements to let same-host nodes use shared memory -->
        <userTransports>
          <transport_id>softfd_udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <initialPeersList>
            <locator><udpv4><address>192.168.10.11</address></udpv4></locator> <!-- mocap PC -->
            <locator><udpv4><address>192.168.10.12</address></udpv4></locator> <!-- robot PC -->
            <locator><udpv4><address>192.168.10.13</address></udpv4></locator> <!-- monitoring PC -->
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
