<?xml version="1.0"?>
<!-- vertinav on a Parrot Bebop 2 (ROS Noetic + bebop_autonomy). Run-book: docs/deploy.md.

  ln -s /abs/path/vertinav/ros ~/catkin_ws/src/vertinav_bebop && (cd ~/catkin_ws && catkin_make)
  roslaunch vertinav_bebop vertinav_bebop.launch python:=/abs/path/vertinav/.venv/bin/python \
      checkpoint:=/abs/path/checkpoint.pt depth_model:=/abs/path/midas_small.onnx \
      depth_scale:=... depth_shift:=... record:=/abs/path/flight.mcap

  Then: rostopic pub -1 /vertinav/engage std_msgs/Empty      (take off, settle, fly the policy)
        rostopic pub -1 /vertinav/land std_msgs/Empty        (land through the node)
        rostopic pub -1 /bebop/land std_msgs/Empty           (land, straight to the driver)
        rostopic pub -1 /bebop/reset std_msgs/Empty          (EMERGENCY: motors off, the drone falls)
-->
<launch>
  <arg name="checkpoint"/>
  <arg name="depth_model" default=""/>  <!-- required unless frames_are_depth -->
  <arg name="frames_are_depth" default="false"/>  <!-- true: image_topic carries metric depth (32FC1) -->
  <arg name="depth_scale" default="1.0"/>
  <arg name="depth_shift" default="0.0"/>
  <arg name="depth_input_size" default="[256, 256]"/>  <!-- [518, 518] for Depth-Anything small -->
  <arg name="record" default=""/>
  <arg name="record_rgb" default="false"/>
  <arg name="auto_engage" default="false"/>
  <arg name="start_driver" default="true"/>
  <arg name="ip" default="192.168.42.1"/>
  <arg name="takeoff_settle" default="5.0"/>
  <arg name="image_topic" default="/bebop/image_raw"/>
  <arg name="use_sim_time" default="false"/>  <!-- true only against a simulator publishing /clock -->
  <arg name="timing_clock" default="monotonic"/>  <!-- "ros": time flight decisions on /clock (SITL only) -->
  <arg name="envelope_file" default=""/>  <!-- a YAML of envelope fields loaded over the ones below (SITL) -->
  <arg name="python" default="python3"/>  <!-- e.g. /home/me/vertinav/.venv/bin/python -->

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>

  <!-- The driver: bebop_autonomy's own launch file, namespace "bebop". -->
  <include if="$(arg start_driver)" file="$(find bebop_driver)/launch/bebop_node.launch">
    <arg name="ip" value="$(arg ip)"/>
  </include>

  <!-- ros/ is a minimal catkin package (link it into catkin_ws/src). launch-prefix runs the script with the
       Python that has vertinav installed (a venv made with the system-site-packages option, so rospy is visible).
       clear_params: parameters left on a running roscore by an earlier run (e.g. `_frames_are_depth:=true`)
       are deleted before these are set; every parameter the node reads is set here. -->
  <node name="vertinav_bebop" pkg="vertinav_bebop" type="vertinav_bebop_node.py" output="screen" required="true"
        launch-prefix="$(arg python)" clear_params="true">
    <param name="checkpoint" value="$(arg checkpoint)"/>
    <param name="frames_are_depth" value="$(arg frames_are_depth)"/>
    <param name="depth_model" value="$(arg depth_model)"/>
    <rosparam param="depth/input_size" subst_value="true">$(arg depth_input_size)</rosparam>
    <param name="depth/output" value="relative_inverse"/>
    <param name="depth/scale" value="$(arg depth_scale)"/>
    <param name="depth/shift" value="$(arg depth_shift)"/>
    <param name="depth/min_depth" value="0.1"/>
    <param name="depth/max_depth" value="6.0"/>
    <param name="depth/threads" value="2"/>

    <!-- Paper §V-B2 envelope: vx {0.2, 0.1} m/s, omega {0.3, 0.15} rad/s, vz {0.2, 0.1} m/s. -->
    <rosparam ns="envelope">
      max_vx: 0.2
      max_wz: 0.3
      max_vz: 0.2
      forward_only: true
      vx_levels: [0.2, 0.1]
      wz_levels: [0.3, 0.15]
      vz_levels: [0.2, 0.1]
      max_twist_linear_x: 0.25    # limits on the cmd_vel fractions themselves (tilt, vertical, yaw rate)
      max_twist_linear_z: 0.25
      max_twist_angular_z: 0.25
    </rosparam>
    <rosparam if="$(eval envelope_file != '')" ns="envelope" command="load" file="$(arg envelope_file)"/>
    <!-- cmd_vel normalisers: read the drone's settings (docs/deploy.md, "Twist scaling"). -->
    <param name="twist/max_linear" value="1.0"/>        <!-- m/s of forward speed at full tilt: CALIBRATE -->
    <param name="twist/max_angular" value="1.7453"/>    <!-- rad/s = SpeedSettingsMaxRotationSpeedCurrent (100 deg/s) -->
    <param name="twist/max_vertical" value="1.0"/>      <!-- m/s = SpeedSettingsMaxVerticalSpeedCurrent -->

    <param name="frame_timeout" value="0.5"/>
    <param name="max_faults" value="5"/>
    <param name="inference_timeout" value="0.25"/>      <!-- s of depth estimation + network per frame -->
    <param name="clock_jump_tolerance" value="0.25"/>   <!-- s of ROS time against the monotonic clock -->
    <param name="watchdog_hz" value="20"/>
    <param name="takeoff_settle" value="$(arg takeoff_settle)"/>
    <param name="auto_engage" value="$(arg auto_engage)"/>
    <param name="timing_clock" value="$(arg timing_clock)"/>
    <param name="record" value="$(arg record)"/>
    <param name="record_rgb" value="$(arg record_rgb)"/>

    <param name="image_topic" value="$(arg image_topic)"/>
    <param name="cmd_vel_topic" value="/bebop/cmd_vel"/>
    <param name="takeoff_topic" value="/bebop/takeoff"/>
    <param name="land_topic" value="/bebop/land"/>
    <param name="reset_topic" value="/bebop/reset"/>
    <param name="odom_topic" value="/bebop/odom"/>
  </node>
</launch>
