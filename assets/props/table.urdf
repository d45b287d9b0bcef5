<?xml version="1.0"?>
<!-- Work table of dpl-testbed: a fixed 1.2 x 1.0 x 0.05 m top whose upper surface is the
     link origin (z = 0), centred 0.35 m in front of the robot base. -->
<robot name="table">
  <link name="table_top">
    <inertial><mass value="30"/><inertia ixx="2.5" ixy="0" ixz="0" iyy="3.6" iyz="0" izz="6"/></inertial>
    <visual>
      <origin xyz="0.35 0 -0.025"/>
      <geometry><box size="1.2 1.0 0.05"/></geometry>
      <material name="wood"><color rgba="0.75 0.65 0.52 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.35 0 -0.025"/>
      <geometry><box size="1.2 1.0 0.05"/></geometry>
    </collision>
  </link>
</robot>
