<?xml version="1.0"?>
<!--
  Hexapod climber (illustrative, configs/robot/hexapod.yaml's layout): six legs of three revolute joints, a fixed tail.
  Body frame = base_link: x lateral (+ right), y fore-aft (+ head, up-slope), z the surface normal
  (away from the surface); m, kg, rad, N m. The whole robot's COM is base_link's origin at the zero
  posture (the body's inertial is placed so), where the feet sit at configs/robot/hexapod.yaml's positions and the tail at (0, -0.45, -0.02).
  Each leg: hip yaw (about z, swings the leg fore-aft), hip pitch and knee (about the body's y axis,
  mirrored on the left so that + lowers the leg on both sides); the foot is a point at the end of the
  shin (foot_fixed), the ankle passive (no torque: the pad turns freely about the normal).
  ASSUMPTIONS (not published data): leg masses 12 g (hip motor), 10 g (thigh with the knee motor),
  5 g (shin and foot); tail tip 20 g; the body takes the rest of the 0.65 kg. Every joint's
  effort limit is 0.176 N m, the stall torque of a 9 g hobby micro servo (1.8 kg cm, SG90 class), an
  assumed stand-in for StickyBot's actuators, which the paper does not list. Link lengths: hip to
  knee 40 mm, knee to foot (20, -20) mm; hips 60 mm inboard of the feet.
  Generated once by a script from these numbers; this file is the source.
-->
<robot name="hexapod_legs">
  <link name="base_link">
    <inertial>
      <origin xyz="-1.15833565436e-19 0.0192307692308 0.00149572649573" rpy="0 0 0"/>
      <mass value="0.468"/>
      <inertia ixx="5.967e-04" ixy="0" ixz="0" iyy="1.034e-03" iyz="0" izz="1.560e-03"/>
    </inertial>
  </link>
  <link name="tail_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
    </inertial>
  </link>
  <joint name="tail_fixed" type="fixed">
    <parent link="base_link"/>
    <child link="tail_tip"/>
    <origin xyz="0 -0.45 -0.02" rpy="0 0 0"/>
  </joint>
  <link name="fr_hip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="8.000e-07" ixy="0" ixz="0" iyy="8.000e-07" iyz="0" izz="8.000e-07"/>
    </inertial>
  </link>
  <link name="fr_thigh">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.667e-07" ixy="0" ixz="0" iyy="1.417e-06" iyz="0" izz="1.417e-06"/>
    </inertial>
  </link>
  <link name="fr_shin">
    <inertial>
      <origin xyz="0.01 0 -0.01" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="8.333e-08" ixy="0" ixz="0" iyy="2.083e-07" iyz="0" izz="2.083e-07"/>
    </inertial>
  </link>
  <link name="fr_foot"/>
  <joint name="fr_hip_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="fr_hip"/>
    <origin xyz="0.03 0.13 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.05" upper="1.05" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="fr_hip_pitch" type="revolute">
    <parent link="fr_hip"/>
    <child link="fr_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.05" upper="1.4" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="fr_knee" type="revolute">
    <parent link="fr_thigh"/>
    <child link="fr_shin"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.57" upper="1.57" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="fr_foot_fixed" type="fixed">
    <parent link="fr_shin"/>
    <child link="fr_foot"/>
    <origin xyz="0.02 0 -0.02" rpy="0 0 0"/>
  </joint>
  <link name="fl_hip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="8.000e-07" ixy="0" ixz="0" iyy="8.000e-07" iyz="0" izz="8.000e-07"/>
    </inertial>
  </link>
  <link name="fl_thigh">
    <inertial>
      <origin xyz="-0.02 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.667e-07" ixy="0" ixz="0" iyy="1.417e-06" iyz="0" izz="1.417e-06"/>
    </inertial>
  </link>
  <link name="fl_shin">
    <inertial>
      <origin xyz="-0.01 0 -0.01" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="8.333e-08" ixy="0" ixz="0" iyy="2.083e-07" iyz="0" izz="2.083e-07"/>
    </inertial>
  </link>
  <link name="fl_foot"/>
  <joint name="fl_hip_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="fl_hip"/>
    <origin xyz="-0.03 0.13 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.05" upper="1.05" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="fl_hip_pitch" type="revolute">
    <parent link="fl_hip"/>
    <child link="fl_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.05" upper="1.4" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="fl_knee" type="revolute">
    <parent link="fl_thigh"/>
    <child link="fl_shin"/>
    <origin xyz="-0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.57" upper="1.57" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="fl_foot_fixed" type="fixed">
    <parent link="fl_shin"/>
    <child link="fl_foot"/>
    <origin xyz="-0.02 0 -0.02" rpy="0 0 0"/>
  </joint>
  <link name="ml_hip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="8.000e-07" ixy="0" ixz="0" iyy="8.000e-07" iyz="0" izz="8.000e-07"/>
    </inertial>
  </link>
  <link name="ml_thigh">
    <inertial>
      <origin xyz="-0.02 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.667e-07" ixy="0" ixz="0" iyy="1.417e-06" iyz="0" izz="1.417e-06"/>
    </inertial>
  </link>
  <link name="ml_shin">
    <inertial>
      <origin xyz="-0.01 0 -0.01" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="8.333e-08" ixy="0" ixz="0" iyy="2.083e-07" iyz="0" izz="2.083e-07"/>
    </inertial>
  </link>
  <link name="ml_foot"/>
  <joint name="ml_hip_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="ml_hip"/>
    <origin xyz="-0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.05" upper="1.05" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="ml_hip_pitch" type="revolute">
    <parent link="ml_hip"/>
    <child link="ml_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.05" upper="1.4" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="ml_knee" type="revolute">
    <parent link="ml_thigh"/>
    <child link="ml_shin"/>
    <origin xyz="-0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.57" upper="1.57" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="ml_foot_fixed" type="fixed">
    <parent link="ml_shin"/>
    <child link="ml_foot"/>
    <origin xyz="-0.02 0 -0.02" rpy="0 0 0"/>
  </joint>
  <link name="mr_hip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="8.000e-07" ixy="0" ixz="0" iyy="8.000e-07" iyz="0" izz="8.000e-07"/>
    </inertial>
  </link>
  <link name="mr_thigh">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.667e-07" ixy="0" ixz="0" iyy="1.417e-06" iyz="0" izz="1.417e-06"/>
    </inertial>
  </link>
  <link name="mr_shin">
    <inertial>
      <origin xyz="0.01 0 -0.01" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="8.333e-08" ixy="0" ixz="0" iyy="2.083e-07" iyz="0" izz="2.083e-07"/>
    </inertial>
  </link>
  <link name="mr_foot"/>
  <joint name="mr_hip_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="mr_hip"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.05" upper="1.05" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="mr_hip_pitch" type="revolute">
    <parent link="mr_hip"/>
    <child link="mr_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.05" upper="1.4" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="mr_knee" type="revolute">
    <parent link="mr_thigh"/>
    <child link="mr_shin"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.57" upper="1.57" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="mr_foot_fixed" type="fixed">
    <parent link="mr_shin"/>
    <child link="mr_foot"/>
    <origin xyz="0.02 0 -0.02" rpy="0 0 0"/>
  </joint>
  <link name="rr_hip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="8.000e-07" ixy="0" ixz="0" iyy="8.000e-07" iyz="0" izz="8.000e-07"/>
    </inertial>
  </link>
  <link name="rr_thigh">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.667e-07" ixy="0" ixz="0" iyy="1.417e-06" iyz="0" izz="1.417e-06"/>
    </inertial>
  </link>
  <link name="rr_shin">
    <inertial>
      <origin xyz="0.01 0 -0.01" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="8.333e-08" ixy="0" ixz="0" iyy="2.083e-07" iyz="0" izz="2.083e-07"/>
    </inertial>
  </link>
  <link name="rr_foot"/>
  <joint name="rr_hip_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="rr_hip"/>
    <origin xyz="0.03 -0.13 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.05" upper="1.05" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="rr_hip_pitch" type="revolute">
    <parent link="rr_hip"/>
    <child link="rr_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.05" upper="1.4" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="rr_knee" type="revolute">
    <parent link="rr_thigh"/>
    <child link="rr_shin"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.57" upper="1.57" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="rr_foot_fixed" type="fixed">
    <parent link="rr_shin"/>
    <child link="rr_foot"/>
    <origin xyz="0.02 0 -0.02" rpy="0 0 0"/>
  </joint>
  <link name="rl_hip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="8.000e-07" ixy="0" ixz="0" iyy="8.000e-07" iyz="0" izz="8.000e-07"/>
    </inertial>
  </link>
  <link name="rl_thigh">
    <inertial>
      <origin xyz="-0.02 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.667e-07" ixy="0" ixz="0" iyy="1.417e-06" iyz="0" izz="1.417e-06"/>
    </inertial>
  </link>
  <link name="rl_shin">
    <inertial>
      <origin xyz="-0.01 0 -0.01" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="8.333e-08" ixy="0" ixz="0" iyy="2.083e-07" iyz="0" izz="2.083e-07"/>
    </inertial>
  </link>
  <link name="rl_foot"/>
  <joint name="rl_hip_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="rl_hip"/>
    <origin xyz="-0.03 -0.13 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.05" upper="1.05" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="rl_hip_pitch" type="revolute">
    <parent link="rl_hip"/>
    <child link="rl_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.05" upper="1.4" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="rl_knee" type="revolute">
    <parent link="rl_thigh"/>
    <child link="rl_shin"/>
    <origin xyz="-0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.57" upper="1.57" effort="0.176" velocity="6.0"/>
  </joint>
  <joint name="rl_foot_fixed" type="fixed">
    <parent link="rl_shin"/>
    <child link="rl_foot"/>
    <origin xyz="-0.02 0 -0.02" rpy="0 0 0"/>
  </joint>
</robot>
