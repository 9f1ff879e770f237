# tf2_msgs' messages from their upstream definitions (ros2/geometry2, Jazzy), for environments without a ROS 2
# install (the PyPI wheels have no tf2_msgs). Same package, type names and type hashes as Jazzy's; only the
# messages (/tf and /tf_static need TFMessage), not the upstream services. scripts/bootstrap.sh builds it
# only where tf2_msgs cannot be imported; next to a ROS 2 install, use that install's tf2_msgs.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
