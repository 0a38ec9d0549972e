<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>q2p_mavlink_bridge</name>
  <version>0.1.0</version>
  <description>PX4 offboard over MAVLink (pymavlink) and a PX4-like vehicle for rehearsal and tests.</description>
  <maintainer email="dev@q2p.invalid">q2p developers</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>q2p_msgs_py</exec_depend>
  <exec_depend>q2p_vehicle</exec_depend>
  <exec_depend>q2p_runtime</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pymavlink</exec_depend>
  <exec_depend>python3-pymavlink</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
