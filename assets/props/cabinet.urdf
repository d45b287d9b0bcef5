<?xml version="1.0"?>
<!-- Cabinet with one drawer for dpl-testbed. Frame: origin on the floor (table top) at the
     centre of the cabinet's front face; +x points out of the front, towards the robot when
     placed facing it. The drawer slides along +x on a prismatic joint (0 ... 0.25 m) with
     viscous damping; its bar handle stands 7 cm off the drawer front, 12.5 cm above the
     floor, low enough under the 16 cm cabinet top for a hand grasping it from above. -->
<robot name="cabinet">
  <material name="cabinet_body"><color rgba="0.55 0.6 0.68 1"/></material>
  <material name="drawer_front"><color rgba="0.2 0.45 0.75 1"/></material>
  <material name="handle"><color rgba="0.95 0.8 0.2 1"/></material>

  <link name="cabinet_body">
    <inertial>
      <origin xyz="-0.15 0 0.1"/>
      <mass value="20"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5"/>
    </inertial>
    <!-- bottom, top, two sides and a back: an open box the drawer slides in -->
    <visual><origin xyz="-0.15 0 0.01"/><geometry><box size="0.3 0.32 0.02"/></geometry><material name="cabinet_body"/></visual>
    <collision><origin xyz="-0.15 0 0.01"/><geometry><box size="0.3 0.32 0.02"/></geometry></collision>
    <visual><origin xyz="-0.15 0 0.15"/><geometry><box size="0.3 0.32 0.02"/></geometry><material name="cabinet_body"/></visual>
    <collision><origin xyz="-0.15 0 0.15"/><geometry><box size="0.3 0.32 0.02"/></geometry></collision>
    <visual><origin xyz="-0.15 0.15 0.08"/><geometry><box size="0.3 0.02 0.12"/></geometry><material name="cabinet_body"/></visual>
    <collision><origin xyz="-0.15 0.15 0.08"/><geometry><box size="0.3 0.02 0.12"/></geometry></collision>
    <visual><origin xyz="-0.15 -0.15 0.08"/><geometry><box size="0.3 0.02 0.12"/></geometry><material name="cabinet_body"/></visual>
    <collision><origin xyz="-0.15 -0.15 0.08"/><geometry><box size="0.3 0.02 0.12"/></geometry></collision>
    <visual><origin xyz="-0.29 0 0.08"/><geometry><box size="0.02 0.28 0.12"/></geometry><material name="cabinet_body"/></visual>
    <collision><origin xyz="-0.29 0 0.08"/><geometry><box size="0.02 0.28 0.12"/></geometry></collision>
  </link>

  <joint name="drawer_slide" type="prismatic">
    <parent link="cabinet_body"/>
    <child link="drawer"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.25" effort="100" velocity="1"/>
    <dynamics damping="20" friction="0.5"/>
  </joint>

  <link name="drawer">
    <inertial>
      <origin xyz="-0.13 0 0.05"/>
      <mass value="1.5"/>
      <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.02"/>
    </inertial>
    <!-- front plate, bottom, sides and back of the drawer box -->
    <visual><origin xyz="-0.005 0 0.0575"/><geometry><box size="0.01 0.27 0.115"/></geometry><material name="drawer_front"/></visual>
    <collision><origin xyz="-0.005 0 0.0575"/><geometry><box size="0.01 0.27 0.115"/></geometry></collision>
    <visual><origin xyz="-0.14 0 0.005"/><geometry><box size="0.26 0.26 0.01"/></geometry><material name="drawer_front"/></visual>
    <collision><origin xyz="-0.14 0 0.005"/><geometry><box size="0.26 0.26 0.01"/></geometry></collision>
    <visual><origin xyz="-0.14 0.125 0.045"/><geometry><box size="0.26 0.01 0.07"/></geometry><material name="drawer_front"/></visual>
    <collision><origin xyz="-0.14 0.125 0.045"/><geometry><box size="0.26 0.01 0.07"/></geometry></collision>
    <visual><origin xyz="-0.14 -0.125 0.045"/><geometry><box size="0.26 0.01 0.07"/></geometry><material name="drawer_front"/></visual>
    <collision><origin xyz="-0.14 -0.125 0.045"/><geometry><box size="0.26 0.01 0.07"/></geometry></collision>
    <!-- bar handle: two posts and a bar 7 cm off the front -->
    <visual><origin xyz="0.035 0.04 0.1"/><geometry><box size="0.07 0.012 0.012"/></geometry><material name="handle"/></visual>
    <collision><origin xyz="0.035 0.04 0.1"/><geometry><box size="0.07 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="0.035 -0.04 0.1"/><geometry><box size="0.07 0.012 0.012"/></geometry><material name="handle"/></visual>
    <collision><origin xyz="0.035 -0.04 0.1"/><geometry><box size="0.07 0.012 0.012"/></geometry></collision>
    <visual><origin xyz="0.07 0 0.1"/><geometry><box size="0.014 0.1 0.014"/></geometry><material name="handle"/></visual>
    <collision><origin xyz="0.07 0 0.1"/><geometry><box size="0.014 0.1 0.014"/></geometry></collision>
  </link>
</robot>
