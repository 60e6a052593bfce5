<?xml version="1.0"?>
<!--
  Shared differential-drive platform (SI units, REP-103: x forward, y left, z up).

  Frames:
    base_footprint  on the ground (z = 0) under the middle of the driving-wheel axle; the
                    planar root joint of the kinematic model moves this frame.
    base_link       the platform frame P (W for the wheelchair): the middle of the axle,
                    wheel_radius above the ground.
  Two driven wheels (continuous joints, positive rotation drives the platform forward)
  at y = +-wheel_separation/2 and one passive caster, plus a box chassis so a viewer
  shows a recognisable platform.
-->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">

  <xacro:macro name="diff_drive"
               params="wheel_radius wheel_separation wheel_width
                       chassis_length chassis_width chassis_height chassis_x chassis_z
                       caster_x caster_radius wheel_speed:=10.0
                       chassis_rgba:='0.25 0.35 0.6 1'">
    <material name="chassis_material"><color rgba="${chassis_rgba}"/></material>
    <material name="wheel_material"><color rgba="0.1 0.1 0.1 1"/></material>

    <link name="base_footprint"/>

    <joint name="base_footprint_joint" type="fixed">
      <parent link="base_footprint"/>
      <child link="base_link"/>
      <origin xyz="0 0 ${wheel_radius}" rpy="0 0 0"/>
    </joint>

    <link name="base_link">
      <visual>
        <origin xyz="${chassis_x} 0 ${chassis_z}" rpy="0 0 0"/>
        <geometry><box size="${chassis_length} ${chassis_width} ${chassis_height}"/></geometry>
        <material name="chassis_material"/>
      </visual>
      <collision>
        <origin xyz="${chassis_x} 0 ${chassis_z}" rpy="0 0 0"/>
        <geometry><box size="${chassis_length} ${chassis_width} ${chassis_height}"/></geometry>
      </collision>
    </link>

    <xacro:macro name="drive_wheel" params="side y">
      <joint name="wheel_${side}_joint" type="continuous">
        <parent link="base_link"/>
        <child link="wheel_${side}_link"/>
        <!-- rotate so that the joint axis (z) points along +y: positive rotation rolls forward -->
        <origin xyz="0 ${y} 0" rpy="${-pi/2} 0 0"/>
        <axis xyz="0 0 1"/>
        <limit effort="100" velocity="${wheel_speed}"/>
      </joint>
      <link name="wheel_${side}_link">
        <visual>
          <geometry><cylinder radius="${wheel_radius}" length="${wheel_width}"/></geometry>
          <material name="wheel_material"/>
        </visual>
        <collision>
          <geometry><cylinder radius="${wheel_radius}" length="${wheel_width}"/></geometry>
        </collision>
      </link>
    </xacro:macro>

    <xacro:drive_wheel side="left" y="${wheel_separation/2}"/>
    <xacro:drive_wheel side="right" y="${-wheel_separation/2}"/>

    <joint name="caster_joint" type="fixed">
      <parent link="base_link"/>
      <child link="caster_link"/>
      <origin xyz="${caster_x} 0 ${caster_radius - wheel_radius}" rpy="0 0 0"/>
    </joint>
    <link name="caster_link">
      <visual>
        <geometry><sphere radius="${caster_radius}"/></geometry>
        <material name="wheel_material"/>
      </visual>
      <collision>
        <geometry><sphere radius="${caster_radius}"/></geometry>
      </collision>
    </link>
  </xacro:macro>
</robot>
