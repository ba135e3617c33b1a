<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>peg_align_bag_tools</name>
  <version>0.1.0</version>
  <description>Record and replay rosbag2 bags of the peg-alignment graph (mcap or sqlite3) without a ROS 2 rosbag2 install, with rosbags.</description>
  <maintainer email="dev@peg-align.invalid">peg_align developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosidl_runtime_py</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>peg_align_interfaces</exec_depend>
  <exec_depend>peg_align_common</exec_depend>
  <exec_depend>peg_align_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>mcap-ros2-support</test_depend>  <!-- the tests read the bags with an independent mcap reader -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
