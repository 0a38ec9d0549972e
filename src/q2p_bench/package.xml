<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>q2p_bench</name>
  <version>0.1.0</version>
  <description>The benchmarks: MPC solvers, edges and robustness, real-time graphs, the Gymnasium envs, and the cores' speed (python -m q2p_bench.NAME).</description>
  <maintainer email="dev@q2p.invalid">q2p developers</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>q2p_msgs_py</exec_depend>
  <exec_depend>q2p_vehicle</exec_depend>
  <exec_depend>q2p_target_model</exec_depend>
  <exec_depend>q2p_quad_sim</exec_depend>
  <exec_depend>q2p_mpc_node</exec_depend>
  <exec_depend>q2p_mavlink_bridge</exec_depend>
  <exec_depend>q2p_bringup</exec_depend>
  <exec_depend>q2p_gym</exec_depend>
  <exec_depend>q2p_runtime</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>gymnasium</exec_depend>
  <exec_depend>python3-gymnasium</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
