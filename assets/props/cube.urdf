<?xml version="1.0"?>
<!-- Pick object of dpl-testbed: a 5 cm wooden-block-like cube of 0.1 kg
     (inertia of a uniform cube: m a^2 / 6). A free body: not fixed to the world. -->
<robot name="pick_cube">
  <link name="cube">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.1667e-5" ixy="0" ixz="0" iyy="4.1667e-5" iyz="0" izz="4.1667e-5"/>
    </inertial>
    <visual>
      <geometry><box size="0.05 0.05 0.05"/></geometry>
      <material name="cube_red"><color rgba="0.85 0.15 0.1 1"/></material>
    </visual>
    <collision>
      <geometry><box size="0.05 0.05 0.05"/></geometry>
    </collision>
  </link>
</robot>
