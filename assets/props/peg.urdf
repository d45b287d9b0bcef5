<?xml version="1.0"?>
<!-- Insertion peg of dpl-testbed: a 2 cm wooden dowel, 10 cm long, 30 g, whose top 3.5 cm
     are squared (2 x 2 cm) where the fingers hold it, as a jig part's gripping faces are:
     flat pads on flat faces hold it against turning. Frame at its centre, axis along z.
     A free body: it starts between the Panda's fingers and is held by friction only. -->
<robot name="peg">
  <material name="peg_wood"><color rgba="0.85 0.62 0.32 1"/></material>
  <link name="peg">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="2.575e-5" ixy="0" ixz="0" iyy="2.575e-5" iyz="0" izz="1.5e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0325"/>
      <geometry><box size="0.02 0.02 0.035"/></geometry>
      <material name="peg_wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0325"/>
      <geometry><box size="0.02 0.02 0.035"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.0175"/>
      <geometry><cylinder radius="0.01" length="0.065"/></geometry>
      <material name="peg_wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0175"/>
      <geometry><cylinder radius="0.01" length="0.065"/></geometry>
    </collision>
  </link>
</robot>
