<?xml version="1.0" encoding="UTF-8" ?>
<!--
  dr_stereo_ros: Fast DDS transports for full-size images and depth maps.

  Fast DDS's default shared-memory segment (512 KiB) is smaller than one
  741x500 rgb8 image (1.1 MB) or 32FC1 map (1.5 MB); best-effort samples that do
  not fit are lost between processes. This profile gives every participant of a
  process a 128 MB segment (a 3840x2160 rgb8 image is 24.9 MB, a 32FC1 map of it
  33.2 MB) and keeps UDPv4 for other hosts. It is the default
  participant profile, so ROS 2 applies it to every node of the process; it sets
  transports only (QoS stays what each node asks for).

  The SENDING process decides: set it for camera drivers and bag players,
      export FASTRTPS_DEFAULT_PROFILES_FILE=$(python3 -m dr_stereo_ros.transport)
  dr_stereo_node and live bag replay (dr-stereo-replay, live mode) apply it when no
  profile or transport of your own is set. See docs/transport.md.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dr_stereo_shm_128mb</transport_id>
      <type>SHM</type>
      <segment_size>134217728</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>dr_stereo_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dr_stereo_large_messages" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dr_stereo_shm_128mb</transport_id>
        <transport_id>dr_stereo_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
