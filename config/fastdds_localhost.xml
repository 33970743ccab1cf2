<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile for this project's own runs (tests, demos, benchmarks):
     shared memory plus UDP on 127.0.0.1 only. ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST already keeps
     traffic on the host; this also keeps every socket bound to loopback instead of 0.0.0.0.
     Used through FASTRTPS_DEFAULT_PROFILES_FILE, set by wmr_slip_control.tools.launch and test/conftest.py. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="wmr_loopback_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm</transport_id>
          <transport_id>udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
