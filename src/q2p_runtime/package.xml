<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>q2p_runtime</name>
  <version>0.1.0</version>
  <description>The runtime every q2p node shares: the node skeleton (node_utils: parameter declaration with descriptors, episodes, entry points, service calls), the ROS-free lock-step tick follower (lockstep) and the ROS environment of every process (ros_env: localhost discovery, a domain per run, the Fast DDS profile).</description>
  <maintainer email="dev@q2p.invalid">q2p developers</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>q2p_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
