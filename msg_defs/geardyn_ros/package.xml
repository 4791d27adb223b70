<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>geardyn_ros</name>
  <version>0.1.0</version>
  <description>Virtual spur-gear test rig: the He-Gunda-Singh (2007) LTV gear-pair model stepped in real time, publishing what the sensors of a gearbox rig see. The Python package lives at the repository root (geardyn_ros/); this directory makes it a colcon package beside geardyn_msgs.</description>
  <maintainer email="geardyn@example.org">geardyn_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>geardyn_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
