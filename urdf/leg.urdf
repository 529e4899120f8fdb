<?xml version="1.0"?>
<!--
  hneuro leg-plus-exoskeleton template (one leg, sagittal plane).

  World = pelvis frame, origin at the hip joint centre, x forward, z up, gravity -z (9.81 m/s^2).
  Joint angles are relative and rotate about the y axis:
    hip    axis -y : positive = hip flexion      (thigh swings forward)
    knee   axis +y : positive = knee flexion     (shank swings backward, 0 = straight)
    ankle  axis +y : positive = plantar flexion  (toe goes down, 0 = neutral)
  The fixed frame `toe` is the endpoint z = (x, z) the controller tracks.

  The numbers below are the nominal subject (H = 1.75 m, M = 75 kg, no exoskeleton).
  `hneuro urdf SUBJECT.toml` rewrites segment lengths, inertials and visuals for a subject
  (hneuro/urdfgen.py); edit geometry or colours here, not the numbers.
-->
<robot name="hneuro_leg">
  <material name="pelvis_grey"><color rgba="0.55 0.55 0.6 1"/></material>
  <material name="segment_skin"><color rgba="0.93 0.76 0.62 1"/></material>
  <material name="exo_frame"><color rgba="0.2 0.3 0.45 1"/></material>

  <link name="pelvis">
    <visual>
      <origin xyz="0 0.06 0.04" rpy="0 0 0"/>
      <geometry><box size="0.16 0.12 0.10"/></geometry>
      <material name="pelvis_grey"/>
    </visual>
  </link>

  <joint name="hip" type="revolute">
    <parent link="pelvis"/>
    <child link="thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.349" upper="2.094" effort="40" velocity="10"/>
  </joint>

  <link name="thigh">
    <inertial>
      <origin xyz="0 0 -0.1857" rpy="0 0 0"/>
      <mass value="7.5"/>
      <inertia ixx="0.1442" ixy="0" ixz="0" iyy="0.1442" iyz="0" izz="0.0144"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.2144" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.4288"/></geometry>
      <material name="segment_skin"/>
    </visual>
    <visual>
      <origin xyz="0 -0.075 -0.2144" rpy="0 0 0"/>
      <geometry><box size="0.04 0.015 0.35"/></geometry>
      <material name="exo_frame"/>
    </visual>
  </link>

  <joint name="knee" type="revolute">
    <parent link="thigh"/>
    <child link="shank"/>
    <origin xyz="0 0 -0.4288" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.269" effort="40" velocity="10"/>
  </joint>

  <link name="shank">
    <inertial>
      <origin xyz="0 0 -0.1864" rpy="0 0 0"/>
      <mass value="3.4875"/>
      <inertia ixx="0.0592" ixy="0" ixz="0" iyy="0.0592" iyz="0" izz="0.0059"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.2153" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.4305"/></geometry>
      <material name="segment_skin"/>
    </visual>
    <visual>
      <origin xyz="0 -0.06 -0.2153" rpy="0 0 0"/>
      <geometry><box size="0.035 0.015 0.34"/></geometry>
      <material name="exo_frame"/>
    </visual>
  </link>

  <joint name="ankle" type="revolute">
    <parent link="shank"/>
    <child link="foot"/>
    <origin xyz="0 0 -0.4305" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349" upper="0.698" effort="60" velocity="10"/>
  </joint>

  <link name="foot">
    <inertial>
      <origin xyz="0.0595 0 -0.0341" rpy="0 0 0"/>
      <mass value="1.0875"/>
      <inertia ixx="0.0044" ixy="0" ixz="0" iyy="0.0044" iyz="0" izz="0.0011"/>
    </inertial>
    <visual>
      <origin xyz="0.0595 0 -0.0512" rpy="0 0 0"/>
      <geometry><box size="0.266 0.09 0.034"/></geometry>
      <material name="segment_skin"/>
    </visual>
  </link>

  <joint name="toe_joint" type="fixed">
    <parent link="foot"/>
    <child link="toe"/>
    <origin xyz="0.1925 0 -0.0683" rpy="0 0 0"/>
  </joint>
  <link name="toe"/>
</robot>
