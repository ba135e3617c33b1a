cmake_minimum_required(VERSION 3.8)
project(peg_align_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/FeaturePoint.msg"
  "msg/ImageEllipse.msg"
  "msg/PositionRecord.msg"
  "msg/HoleTruth.msg"
  "msg/AlignResult.msg"
  "srv/SelectFeature.srv"
  "srv/DetectFeatures.srv"
  "srv/SweepControl.srv"
  "srv/GetSimTruth.srv"
  "action/Align.action"
  "action/MoveTo.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
