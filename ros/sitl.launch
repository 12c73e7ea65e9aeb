<?xml version="1.0"?>
<!-- Software in the loop: the simulated Bebop 2 (ros/vertinav_sitl_node.py) and the real node with its real
  launch parameters (ros/vertinav_bebop.launch, driver off, frames_are_depth, ROS time). docs/deploy.md,
  "Software in the loop". Without a catkin workspace, put ros/ on the package path:

  ROS_PACKAGE_PATH=$PWD/ros:$ROS_PACKAGE_PATH roslaunch vertinav_bebop sitl.launch map:=map_a \
      checkpoint:=checkpoints/d3qn_proposed.pt

  Relative paths (checkpoint, envelope_file, record, result) are taken from the checkout's root.
  envelope_file:=ros/sitl_training_envelope.yaml flies the training speeds instead of the paper's envelope.
-->
<launch>
  <arg name="map" default="map_a"/>
  <arg name="checkpoint"/>
  <arg name="root" default="$(dirname)/.."/>
  <arg name="python" default="$(arg root)/.venv/bin/python"/>
  <arg name="start_index" default="0"/>
  <arg name="start" default="ground"/>      <!-- ground: take off to takeoff_height; air: hover at the start pose -->
  <arg name="seed" default="0"/>
  <arg name="rate" default="1.0"/>          <!-- simulated s per wall s; 0 = as fast as the machine goes -->
  <arg name="duration" default="0"/>        <!-- simulated s, then the sim writes the result and all stop; 0 = never -->
  <arg name="camera_rate" default="30.0"/>
  <arg name="camera_latency" default="0.0"/>
  <arg name="camera_drop" default="0.0"/>
  <arg name="camera_stop_at" default="-1"/>
  <arg name="camera_encoding" default="32FC1"/>
  <arg name="takeoff_height" default="1.0"/>
  <arg name="takeoff_settle" default="5.0"/>
  <arg name="auto_engage" default="true"/>
  <arg name="envelope_file" default=""/>
  <arg name="record" default=""/>
  <arg name="result" default=""/>

  <arg name="_ckpt" value="$(eval checkpoint if checkpoint.startswith('/') else root + '/' + checkpoint)"/>
  <arg name="_env" value="$(eval envelope_file if envelope_file == '' or envelope_file.startswith('/') else root + '/' + envelope_file)"/>
  <arg name="_rec" value="$(eval record if record == '' or record.startswith('/') else root + '/' + record)"/>
  <arg name="_res" value="$(eval result if result == '' or result.startswith('/') else root + '/' + result)"/>

  <node name="sitl_bebop" pkg="vertinav_bebop" type="vertinav_sitl_node.py" output="screen" required="true"
        launch-prefix="$(arg python)" clear_params="true">
    <param name="map" value="$(arg map)"/>
    <param name="checkpoint" value="$(arg _ckpt)"/>
    <param name="start_index" value="$(arg start_index)"/>
    <param name="start" value="$(arg start)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="duration" value="$(arg duration)"/>
    <param name="camera/rate_hz" value="$(arg camera_rate)"/>
    <param name="camera/latency" value="$(arg camera_latency)"/>
    <param name="camera/drop" value="$(arg camera_drop)"/>
    <param name="camera/stop_at" value="$(arg camera_stop_at)"/>
    <param name="camera/encoding" value="$(arg camera_encoding)"/>
    <param name="twist/max_linear" value="1.0"/>      <!-- the node's normalisers: the driver's limits -->
    <param name="twist/max_angular" value="1.7453"/>
    <param name="twist/max_vertical" value="1.0"/>
    <param name="takeoff_height" value="$(arg takeoff_height)"/>
    <param name="cmd_vel_timeout" value="0.2"/>
    <param name="odom_hz" value="10.0"/>
    <param name="result" value="$(arg _res)"/>
    <param name="wait_for_node" value="true"/>
  </node>

  <include file="$(find vertinav_bebop)/vertinav_bebop.launch">
    <arg name="checkpoint" value="$(arg _ckpt)"/>
    <arg name="frames_are_depth" value="$(eval camera_encoding == '32FC1')"/>
    <arg name="start_driver" value="false"/>
    <arg name="use_sim_time" value="true"/>
    <arg name="timing_clock" value="ros"/>
    <arg name="auto_engage" value="$(arg auto_engage)"/>
    <arg name="takeoff_settle" value="$(arg takeoff_settle)"/>
    <arg name="envelope_file" value="$(arg _env)"/>
    <arg name="record" value="$(arg _rec)"/>
    <arg name="python" value="$(arg python)"/>
  </include>
</launch>
