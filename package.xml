<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rbla_ros</name>
  <version>0.1.0</version>
  <description>Emulator, mode controller and tools for a mechanical regenerative brake and launch assist (RBLA) with an open differential and elastic storage.</description>
  <maintainer email="maintainers@users.noreply.rblaros.example">rbla_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <!-- cantools has no rosdep key either: `pip install cantools==45.1.0` (crccheck, which
       the codec imports too, comes with it). -->
  <!-- The mcap Python library has no rosdep key: `pip install mcap==1.6.0` (see README). -->
  <!-- The design tools: `pip install numba==0.68.1 distributed==2026.8.0 pyarrow==26.0.1`.
       Without numba the cycle evaluation runs interpreted (same numbers, about 30x slower);
       without distributed `rbla_design sweep` refuses with that name; without pyarrow the
       sweep writes CSV only. -->
  <!-- The live view: `pip install foxglove-sdk==0.30.3` (no rosdep key). -->
  <exec_depend>lifecycle_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
