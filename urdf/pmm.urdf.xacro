<?xml version="1.0"?>
<!--
  PMM: planar mobile manipulator of the dissertation (Fig. 5.4, 6.3; SPEC section 3).
  A planar 3R arm (l1 = l2 = l3 = 0.6 m) whose base sits on the platform x-axis at
  l_A = 0.4 m from the axle middle P; differential drive with wheel base w_b = 0.8 m and
  wheel radius w_r = 0.2 m. All arm joints turn about the vertical axis, so the
  end-effector moves in a horizontal plane. Joint speed limits are ours (the dissertation
  gives none).
-->
<robot name="pmm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:include filename="diff_drive.xacro"/>

  <xacro:property name="w_r" value="0.2"/>
  <xacro:property name="w_b" value="0.8"/>
  <xacro:property name="l_A" value="0.4"/>
  <xacro:property name="l_1" value="0.6"/>
  <xacro:property name="l_2" value="0.6"/>
  <xacro:property name="l_3" value="0.6"/>
  <xacro:property name="deck" value="0.12"/>  <!-- arm plane above the axle [m] -->
  <xacro:property name="joint_speed" value="2.0"/>  <!-- [rad/s] -->

  <xacro:diff_drive wheel_radius="${w_r}" wheel_separation="${w_b}" wheel_width="0.08"
                    chassis_length="1.1" chassis_width="0.66" chassis_height="0.16"
                    chassis_x="0.2" chassis_z="0.0"
                    caster_x="0.6" caster_radius="0.08"/>

  <material name="arm_material"><color rgba="0.85 0.45 0.1 1"/></material>
  <material name="joint_material"><color rgba="0.3 0.3 0.3 1"/></material>

  <joint name="arm_mount_joint" type="fixed">
    <parent link="base_link"/>
    <child link="arm_base_link"/>
    <origin xyz="${l_A} 0 ${deck}" rpy="0 0 0"/>
  </joint>
  <link name="arm_base_link">
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.04"/></geometry>
      <material name="joint_material"/>
    </visual>
  </link>

  <!-- one planar link: joint about z at the parent's frame, link of length `length` along x -->
  <xacro:macro name="planar_link" params="i parent length offset">
    <joint name="joint_${i}" type="revolute">
      <parent link="${parent}"/>
      <child link="link_${i}"/>
      <origin xyz="${offset} 0 0" rpy="0 0 0"/>
      <axis xyz="0 0 1"/>
      <limit lower="${-pi}" upper="${pi}" effort="100" velocity="${joint_speed}"/>
    </joint>
    <link name="link_${i}">
      <visual>
        <origin xyz="${length/2} 0 0.02" rpy="0 ${pi/2} 0"/>
        <geometry><cylinder radius="0.03" length="${length}"/></geometry>
        <material name="arm_material"/>
      </visual>
      <visual>
        <origin xyz="0 0 0.02" rpy="0 0 0"/>
        <geometry><cylinder radius="0.05" length="0.06"/></geometry>
        <material name="joint_material"/>
      </visual>
    </link>
  </xacro:macro>

  <xacro:planar_link i="1" parent="arm_base_link" length="${l_1}" offset="0"/>
  <xacro:planar_link i="2" parent="link_1" length="${l_2}" offset="${l_1}"/>
  <xacro:planar_link i="3" parent="link_2" length="${l_3}" offset="${l_2}"/>

  <joint name="ee_joint" type="fixed">
    <parent link="link_3"/>
    <child link="ee_link"/>
    <origin xyz="${l_3} 0 0" rpy="0 0 0"/>
  </joint>
  <link name="ee_link">
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="joint_material"/>
    </visual>
  </link>
</robot>
