cmake_minimum_required(VERSION 3.8)
project(softfd_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# Every interface is listed by name: a file left out of this list is not built,
# and test/test_workspace.py fails when the list and the folders disagree.
set(msg_files
  "msg/ActuatorCommand.msg"
  "msg/ActuatorState.msg"
  "msg/Markers.msg"
  "msg/EndEffectorState.msg"
  "msg/ReducedState.msg"
  "msg/Fault.msg"
  "msg/FaultTruth.msg"
  "msg/FaultStatus.msg"
  "msg/FaultAlarm.msg"
  "msg/FaultDiagnosis.msg"
)
set(srv_files
  "srv/InjectFault.srv"
  "srv/ClearFault.srv"
  "srv/Rearm.srv"
  "srv/SaveModel.srv"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  ${srv_files}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
