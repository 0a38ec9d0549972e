<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>q2p_target_model</name>
  <version>0.1.0</version>
  <description>The Skywalker X8 target: JSBSim model, trim, predictor, target_model node, scenario player, flight-log replay.</description>
  <maintainer email="dev@q2p.invalid">q2p developers</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>q2p_msgs_py</exec_depend>
  <exec_depend>q2p_vehicle</exec_depend>
  <exec_depend>q2p_native</exec_depend>
  <exec_depend>q2p_runtime</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>jsbsim</exec_depend>
  <exec_depend>python3-jsbsim</exec_depend>
  <exec_depend>python3-pymavlink</exec_depend>
  <exec_depend>python3-pyulog</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
