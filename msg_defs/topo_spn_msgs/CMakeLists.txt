cmake_minimum_required(VERSION 3.8)
project(topo_spn_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TopologicalMap.msg"
  "msg/SemanticMap.msg"
  "msg/Room.msg"
  "msg/RoomAnnotations.msg"
  "srv/SaveMap.srv"
  "srv/LoadMap.srv"
  "srv/LoadModel.srv"
  "srv/Infer.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
