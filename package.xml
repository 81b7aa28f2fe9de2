<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>kdecomp_ros</name>
  <version>0.1.0</version>
  <description>
    Model-free kinematic recalibration of serial robot arms by kinematics decomposition:
    the forward kinematics is learned as a composition of per-chain PSOM or GMM/GMR models
    that are trained and adapted online without intermediate markers, with ROS 2 nodes for a
    simulated arm, an online learner, an evaluator and an MCAP recorder.
  </description>
  <maintainer email="maintainer@example.com">kdecomp_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>urdfdom_py</exec_depend>
  <!-- python3-threadpoolctl and these PyPI-only ones (requirements.txt pins them) have no
       key in rosdep's own database: rosdep/kdecomp_ros.yaml defines them
       (docs/REAL_ROBOT.md). -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-gmr-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
