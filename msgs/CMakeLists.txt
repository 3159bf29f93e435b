cmake_minimum_required(VERSION 3.8)
project(gsg_msgs)

# The ROS 2 interface package of gsg. The same .msg/.srv files generate the Rust types of the
# gsg-msgs crate (build.rs) and the Python test peers (tests/peers/msggen.py).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Cell.msg"
  "msg/AgentSensor.msg"
  "msg/TeamState.msg"
  "msg/TeamStates.msg"
  "msg/Action.msg"
  "msg/Signal.msg"
  "msg/Notify.msg"
  "msg/WorldState.msg"
  "msg/EpisodeSummary.msg"
  "msg/Deployment.msg"
  "srv/GetDeployment.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
