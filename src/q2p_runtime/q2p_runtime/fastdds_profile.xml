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
  <profiles>
    <participant profile_name="q2p" is_default_profile="true">
      <rtps>
        <!-- The builtin writers' sender thread (dds.asyn.*: discovery traffic) runs as an ordinary
             thread (SCHED_OTHER, 0) in a real-time node too (ros_env.DDS_ORDINARY_THREAD_PREFIXES):
             at the node's SCHED_FIFO, pinned with the node's other threads, one spun at 100 % of
             its CPU for minutes and the threads it waited on never ran again. -->
        <builtin_controllers_sender_thread>
          <scheduling_policy>0</scheduling_policy>
          <priority>0</priority>
        </builtin_controllers_sender_thread>
      </rtps>
    </participant>
  </profiles>
</dds>
