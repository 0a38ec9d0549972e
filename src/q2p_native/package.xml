<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>q2p_native</name>
  <version>0.1.0</version>
  <description>The build and load system of q2p's C code (no ROS): every package's fixed C helpers (Helper, built at setup by `python -m q2p_native build`, loaded with ctypes), the compile step and cache of generated code, and typed ctypes pointers to NumPy buffers.</description>
  <maintainer email="dev@q2p.invalid">q2p developers</maintainer>
  <license>BSD-3-Clause</license>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
