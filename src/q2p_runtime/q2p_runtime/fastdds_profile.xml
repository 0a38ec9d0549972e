<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS settings of every q2p process (q2p_runtime.ros_env; a user's own
     FASTRTPS_DEFAULT_PROFILES_FILE replaces this file). Discovery between two participants of one
     process goes through the transport, not intra-process delivery: with it, Fast DDS 2.14 can
     deadlock when one participant is deleted while another removes a remote participant whose
     lease expired (seen as a test process hung in rclpy's context shutdown). User data between
     them still takes the intra-process path. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <library_settings>
    <intraprocess_delivery>USER_DATA_ONLY</intraprocess_delivery>
  </library_settings>
</dds>
