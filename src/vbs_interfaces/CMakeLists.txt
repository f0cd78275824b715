cmake_minimum_required(VERSION 3.16)
project(vbs_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

# ROS 2 Jazzy from PyPI wheels: the wheels' exported *__rosidl_generator_py targets
# carry include directories of the machine that built them (/opt/python/cpXY-...).
# CMake rejects non-existent include paths, so drop the missing ones. A no-op on a
# normal ROS install, where every exported path exists.
function(vbs_drop_missing_include_dirs)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs)
      set(_kept "")
      foreach(_d IN LISTS _dirs)
        if(EXISTS "${_d}" OR _d MATCHES "^\\$<")
          list(APPEND _kept "${_d}")
        endif()
      endforeach()
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()

set(msg_files
  "msg/BallastCommand.msg"
  "msg/PumpCommand.msg"
  "msg/ValveCommand.msg"
  "msg/TankState.msg"
  "msg/VehicleState.msg"
  "msg/UnoTelemetry.msg"
  "msg/ControllerStatus.msg"
  "msg/ActuatorState.msg"
  "msg/GoalEvent.msg"
)
set(srv_files
  "srv/SetMode.srv"
  "srv/Calibrate.srv"
  "srv/InjectFault.srv"
)
set(action_files
  "action/GoToDepth.action"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files} ${srv_files} ${action_files}
  DEPENDENCIES std_msgs builtin_interfaces action_msgs
)
vbs_drop_missing_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
