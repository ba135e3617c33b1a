<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>peg_align_control</name>
  <version>0.1.0</version>
  <description>Uncalibrated alignment action server (Yoshimi and Allen 1995), and its command-line client.</description>
  <maintainer email="dev@peg-align.invalid">peg_align developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>peg_align_interfaces</exec_depend>
  <exec_depend>peg_align_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>peg_align_vision</test_depend>  <!-- the unit tests' synthetic cell fits with its image_ellipse -->
  <test_depend>builtin_interfaces</test_depend>  <!-- test_track_start builds stamped FeaturePoints -->
  <test_depend>std_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
