<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>q2p_gym</name>
  <version>0.1.0</version>
  <description>Gymnasium environments over the mimicry loop: X8 tasks, the in-process (core) and lock-step ROS graph (ros) backends.</description>
  <maintainer email="dev@q2p.invalid">q2p developers</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>q2p_msgs_py</exec_depend>
  <exec_depend>q2p_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>q2p_target_model</exec_depend>
  <exec_depend>q2p_quad_sim</exec_depend>
  <exec_depend>q2p_runtime</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-gymnasium</exec_depend>
  <exec_depend>python3-onnx</exec_depend>
  <exec_depend>python3-onnxruntime</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
