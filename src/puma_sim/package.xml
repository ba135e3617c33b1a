<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>puma_sim</name>
  <version>0.1.0</version>
  <description>Simulated Puma 560 (pybullet) with an uncalibrated wrist camera, a block with small holes, and a Cartesian move_to driver.</description>
  <maintainer email="dev@peg-align.invalid">peg_align developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>peg_align_interfaces</exec_depend>
  <exec_depend>peg_align_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>  <!-- the arm's TF tree; the node runs without it (the PyPI wheels lack it) -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>  <!-- a pip key: no distribution packages pybullet -->
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- test_scene_style.py checks the tracker still finds the holes on each scene style -->
  <test_depend>peg_align_vision</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
