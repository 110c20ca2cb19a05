<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>physguide_perception</name>
  <version>0.1.0</version>
  <description>Keypoint formats and checks, the image keypoint detector and the learned kinematic estimator of physguide.</description>
  <maintainer email="maintainers@physguide.dev">physguide maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>physguide_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- onnxruntime, opencv-contrib-python-headless, mediapipe: pip (see README) -->
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>physguide_physics</exec_depend>
  <!-- onnxruntime has no rosdep key: pip install onnxruntime (see requirements/pip-mode.txt) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
