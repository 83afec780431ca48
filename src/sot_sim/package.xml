<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sot_sim</name>
  <version>0.1.0</version>
  <description>
    Simulated Talos driven by a stack of tasks, a simulated mocap source and a bag recorder:
    the test bench for task_recognition.
  </description>
  <maintainer email="dev@example.com">Task Recognition Team</maintainer>
  <license>Apache-2.0</license>

  <!-- every module the package imports (test/test_package_dependencies.py checks it), by rosdep key -->
  <exec_depend>task_recognition</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>example-robot-data</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <!-- pip only (no rosdep key in ros/rosdistro; requirements.txt installs them): pin-pink -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
