<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>task_recognition</name>
  <version>0.1.0</version>
  <description>
    Recognition of the tasks a humanoid robot (Talos) is executing, by reverse control
    (Hak, Mansard, Stasse, Laumond 2012): stack-of-tasks core, recognizer and mocap IK nodes.
  </description>
  <maintainer email="dev@example.com">Task Recognition Team</maintainer>
  <license>Apache-2.0</license>

  <!-- every module the package imports (test/test_package_dependencies.py checks it), by rosdep key -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>example-robot-data</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>coal</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <!-- pip only (no rosdep key in ros/rosdistro; requirements.txt installs them): mcap, pin-pink,
       meshcat, u-msgpack-python, fast-simplification, dask, distributed, threadpoolctl -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
