<?xml version="1.0"?>
<!-- A spatial 3-DOF test chain of flexjoint: base yaw about z, then shoulder and elbow
     pitch about y, with rotated joint frames, off-diagonal inertia products and a sensor
     mass on a fixed joint, so that the dynamics are exercised beyond the planar case.
     Not a real robot; its flexible-joint data are in arm3.toml. -->
<robot name="arm3">
  <link name="world"/>

  <joint name="mount" type="fixed">
    <origin xyz="0 0 0.1" rpy="0 0 0.3"/>
    <parent link="world"/>
    <child link="pedestal"/>
  </joint>

  <link name="pedestal">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
    </visual>
  </link>

  <joint name="yaw" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="pedestal"/>
    <child link="turret"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="50" velocity="10"/>
  </joint>

  <link name="turret">
    <inertial>
      <origin xyz="0.01 0.0 0.05" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="0.0001" iyy="0.005" iyz="-0.0001" izz="0.003"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.1"/></geometry>
      <material name="blue"><color rgba="0.2 0.45 0.8 1"/></material>
    </visual>
  </link>

  <joint name="shoulder" type="revolute">
    <origin xyz="0 0 0.1" rpy="1.5707963267948966 0 0"/>
    <parent link="turret"/>
    <child link="upper_arm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="50" velocity="10"/>
  </joint>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0.15 0.005 0" rpy="0 0 0.1"/>
      <mass value="0.8"/>
      <inertia ixx="0.0004" ixy="0.00005" ixz="0" iyy="0.0062" iyz="0" izz="0.0061"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry><box size="0.3 0.04 0.04"/></geometry>
      <material name="orange"><color rgba="0.9 0.55 0.15 1"/></material>
    </visual>
  </link>

  <joint name="sensor_mount" type="fixed">
    <origin xyz="0.2 0 0.03" rpy="0 0 0"/>
    <parent link="upper_arm"/>
    <child link="sensor"/>
  </joint>

  <link name="sensor">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.00002" iyz="0" izz="0.00002"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="red"><color rgba="0.85 0.2 0.2 1"/></material>
    </visual>
  </link>

  <joint name="elbow" type="revolute">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <axis xyz="0 0.1 0.995"/>
    <limit lower="-2.5" upper="2.5" effort="30" velocity="10"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.12 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0002" ixy="0" ixz="0.00001" iyy="0.0025" iyz="0" izz="0.0024"/>
    </inertial>
    <visual>
      <origin xyz="0.12 0 0" rpy="0 0 0"/>
      <geometry><box size="0.24 0.03 0.03"/></geometry>
      <material name="green"><color rgba="0.3 0.7 0.3 1"/></material>
    </visual>
  </link>
</robot>
