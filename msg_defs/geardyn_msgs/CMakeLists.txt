cmake_minimum_required(VERSION 3.16)
project(geardyn_msgs)

# Built two ways: by colcon in an ordinary ROS 2 workspace, and by scikit-build-core as
# part of `pip install .` against the ROS 2 wheels from PyPI. In the second case the
# prefix that holds those wheels (the build environment) is found from an installed module.
if(DEFINED SKBUILD AND NOT DEFINED GEARDYN_ROS_PREFIX)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c
      "import ament_package, pathlib; print(pathlib.Path(ament_package.__file__).resolve().parents[4])"
    OUTPUT_VARIABLE GEARDYN_ROS_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE
    COMMAND_ERROR_IS_FATAL ANY)
  message(STATUS "ROS 2 wheels prefix: ${GEARDYN_ROS_PREFIX}")
endif()
if(DEFINED GEARDYN_ROS_PREFIX)
  list(PREPEND CMAKE_PREFIX_PATH "${GEARDYN_ROS_PREFIX}")
  set(ENV{AMENT_PREFIX_PATH} "${GEARDYN_ROS_PREFIX}")
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

if(DEFINED GEARDYN_ROS_PREFIX)
  # The message wheels export targets whose include directories name paths of the
  # machine that built the wheels; drop the ones that do not exist here.
  foreach(pkg builtin_interfaces std_msgs service_msgs rosidl_runtime_c rosidl_typesupport_interface)
    foreach(tgt IN ITEMS ${${pkg}_TARGETS})
      if(TARGET ${tgt})
        get_target_property(dirs ${tgt} INTERFACE_INCLUDE_DIRECTORIES)
        if(dirs)
          set(kept "")
          foreach(d IN LISTS dirs)
            if(EXISTS "${d}" OR d MATCHES "^\\$<")
              list(APPEND kept "${d}")
            endif()
          endforeach()
          set_target_properties(${tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
        endif()
      endif()
    endforeach()
  endforeach()
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SignalBlock.msg"
  "msg/GearboxState.msg"
  "msg/TachPulses.msg"
  "msg/Fault.msg"
  "msg/GroundTruth.msg"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
