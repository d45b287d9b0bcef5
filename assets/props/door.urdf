<?xml version="1.0"?>
<!-- Door for dpl-testbed. Frame: origin on the floor (table top) at the middle of the
     closed door's front face; +x points out of the front. The door hangs on a vertical
     hinge at y = +0.15 m and swings open towards +x (revolute about +z, 0 ... 1.6 rad,
     viscous damping); a bar handle stands 7 cm off the door near its free edge, 4 cm
     below the top so a hand grasping it from above clears the door. -->
<robot name="door">
  <material name="frame"><color rgba="0.45 0.32 0.22 1"/></material>
  <material name="door_panel"><color rgba="0.2 0.6 0.35 1"/></material>
  <material name="handle"><color rgba="0.95 0.8 0.2 1"/></material>

  <link name="door_frame">
    <inertial>
      <origin xyz="-0.05 0 0.15"/>
      <mass value="10"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/>
    </inertial>
    <!-- hinge post and a back wall the door closes against -->
    <visual><origin xyz="-0.02 0.175 0.14"/><geometry><box size="0.04 0.03 0.28"/></geometry><material name="frame"/></visual>
    <collision><origin xyz="-0.02 0.175 0.14"/><geometry><box size="0.04 0.03 0.28"/></geometry></collision>
    <visual><origin xyz="-0.02 -0.175 0.14"/><geometry><box size="0.04 0.03 0.28"/></geometry><material name="frame"/></visual>
    <collision><origin xyz="-0.02 -0.175 0.14"/><geometry><box size="0.04 0.03 0.28"/></geometry></collision>
    <visual><origin xyz="-0.06 0 0.14"/><geometry><box size="0.02 0.38 0.28"/></geometry><material name="frame"/></visual>
    <collision><origin xyz="-0.06 0 0.14"/><geometry><box size="0.02 0.38 0.28"/></geometry></collision>
  </link>

  <joint name="door_hinge" type="revolute">
    <parent link="door_frame"/>
    <child link="door_panel"/>
    <origin xyz="0 0.15 0.01" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.6" effort="50" velocity="2"/>
    <dynamics damping="2" friction="0.2"/>
  </joint>

  <link name="door_panel">
    <inertial>
      <origin xyz="-0.01 -0.15 0.12"/>
      <mass value="1.5"/>
      <inertia ixx="0.018" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.011"/>
    </inertial>
    <visual><origin xyz="-0.01 -0.15 0.12"/><geometry><box size="0.02 0.29 0.24"/></geometry><material name="door_panel"/></visual>
    <collision><origin xyz="-0.01 -0.15 0.12"/><geometry><box size="0.02 0.29 0.24"/></geometry></collision>
    <!-- bar handle near the free edge: two posts and a bar along y -->
    <visual><origin xyz="0.035 -0.2 0.21"/><geometry><box size="0.07 0.012 0.012"/></geometry><material name="handle"/></visual>
    <collision><origin xyz="0.035 -0.2 0.21"/><geometry><box size="0.07 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="0.035 -0.28 0.21"/><geometry><box size="0.07 0.012 0.012"/></geometry><material name="handle"/></visual>
    <collision><origin xyz="0.035 -0.28 0.21"/><geometry><box size="0.07 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="0.07 -0.24 0.21"/><geometry><box size="0.014 0.1 0.014"/></geometry><material name="handle"/></visual>
    <collision><origin xyz="0.07 -0.24 0.21"/><geometry><box size="0.014 0.1 0.014"/></geometry></collision>
  </link>
</robot>
