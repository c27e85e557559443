cmake_minimum_required(VERSION 3.16)
project(reisom_msgs)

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
    message(FATAL_ERROR "reisom_msgs: cannot ask ${Python3_EXECUTABLE} for sys.prefix; set AMENT_PREFIX_PATH")
  endif()
  list(APPEND CMAKE_PREFIX_PATH "${_reisom_python_prefix}")
  set(ENV{AMENT_PREFIX_PATH} "${_reisom_python_prefix}")
  message(STATUS "reisom_msgs: using the ROS prefix of ${Python3_EXECUTABLE}: ${_reisom_python_prefix}")
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(shape_msgs REQUIRED)

# Every definition in msg/ and srv/ (sorted so the generated code does not depend on directory order).
file(GLOB _reisom_msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS "msg/*.msg")
file(GLOB _reisom_srv_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS "srv/*.srv")
list(SORT _reisom_msg_files)
list(SORT _reisom_srv_files)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_reisom_msg_files}
  ${_reisom_srv_files}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs shape_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
