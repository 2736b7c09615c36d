cmake_minimum_required(VERSION 3.16)
project(gt_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TurbineSignals.msg"
  "msg/Excitation.msg"
  "msg/SimTruth.msg"
  "msg/OuterLoopCommand.msg"
  "msg/HammersteinModel.msg"
  "msg/ValveHealth.msg"
  "msg/GeneralizedPlant.msg"
  "msg/ControllerStatus.msg"
  "msg/OuterController.msg"
  "srv/SetFault.srv"
  "srv/SetExcitation.srv"
  "srv/SetLoad.srv"
  "srv/SetScenario.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)


# ROS 2 from PyPI wheels: the exported <pkg>::<pkg>__rosidl_generator_py targets carry the include
# paths of the wheel build host's Python and numpy (e.g. /opt/python/cp311-cp311/...). Point every
# such imported target at this interpreter's instead (checked at generate time, so doing it last works).
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_tgt IN LISTS _imported)
  if(_tgt MATCHES "__rosidl_generator_py$")
    get_target_property(_incs ${_tgt} INTERFACE_INCLUDE_DIRECTORIES)
    set(_kept "")
    foreach(_inc IN LISTS _incs)
      if(_inc AND NOT _inc MATCHES "/opt/python/|numpy|/include/python3")
        list(APPEND _kept "${_inc}")
      endif()
    endforeach()
    list(APPEND _kept ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
    set_target_properties(${_tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
