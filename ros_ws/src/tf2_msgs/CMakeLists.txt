cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# ROS 2 from PyPI wheels (no setup.bash to source): the ament index and the CMake packages live in the Python
# prefix of the interpreter that has the wheels. Point CMake and ament at it when the environment does not.
# A sourced ROS install (AMENT_PREFIX_PATH set) is left untouched.
if("$ENV{AMENT_PREFIX_PATH}" STREQUAL "")
  if(NOT Python3_EXECUTABLE)
    find_package(Python3 REQUIRED COMPONENTS Interpreter)
  endif()
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c "import sys; print(sys.prefix)"
    OUTPUT_VARIABLE _reisom_python_prefix OUTPUT_STRIP_TRAILING_WHITESPACE
    RESULT_VARIABLE _reisom_python_rc)
  if(NOT _reisom_python_rc EQUAL 0 OR _reisom_python_prefix STREQUAL "")
    message(FATAL_ERROR "tf2_msgs: cannot ask ${Python3_EXECUTABLE} for sys.prefix; set AMENT_PREFIX_PATH")
  endif()
  list(APPEND CMAKE_PREFIX_PATH "${_reisom_python_prefix}")
  set(ENV{AMENT_PREFIX_PATH} "${_reisom_python_prefix}")
  message(STATUS "tf2_msgs: using the ROS prefix of ${Python3_EXECUTABLE}: ${_reisom_python_prefix}")
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# The standard definition of tf2_msgs/msg/TFMessage: the same type name and RIHS01 hash as ROS 2 Jazzy's tf2_msgs.
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
