<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>smc_tracker</name>
  <version>0.1.0</version>
  <description>Sliding-mode trajectory tracking with an approach angle for differential-drive robots (Lee, Choi, Park, IJCAS): numerical core, reference / controller / simulated-robot / recorder nodes, bag analysis.</description>
  <maintainer email="dev@smc-tracker.local">smc_tracker developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <!-- rosdep keys of rosdistro's rosdep/python.yaml (test/test_dependencies.py) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags (bag reading and writing) has no rosdep key: install it with pip
       (pip install 'rosbags>=0.10', as setup.py install_requires says); it brings
       ruamel.yaml, lz4, numpy and zstandard itself. -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
