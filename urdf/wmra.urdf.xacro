<?xml version="1.0"?>
<!--
  WMRA: the 7-DoF arm of the USF wheelchair-mounted robotic arm on a power wheelchair
  (dissertation ch. 8-9; SPEC section 3). SI units, REP-103 axes.

  Wheelchair: wheel base L1 = 0.560 m, wheel radius L5 = 0.168 m; the wheelchair frame W
  (base_link) is the middle of the driving axle, L5 above the floor (z = 0). The arm base
  frame A (arm_base_link) is at (L2, L3, L4) = (0.440, 0.230, 0.182) m from W with W's
  orientation.

  Arm: modified (Craig) D-H, all revolute, a_{i-1} = 0. A modified D-H step
  RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i) with a = 0 equals
  RotX(alpha_{i-1}) TransZ(d_i) RotZ(theta_i), i.e. a URDF joint whose origin is
  xyz = (0, -d_i sin(alpha_{i-1}), d_i cos(alpha_{i-1})), rpy = (alpha_{i-1}, 0, 0)
  and whose axis is z. link_i is D-H frame i; the end-effector E (ee_link) is frame 7.

  Joint limits: +-170 deg joints 1-5, +-100 deg joint 6, +-200 deg joint 7 (section 9.6.1).
  Joint speed limits are ours (the dissertation gives none): `joint_speed` below.
-->
<robot name="wmra" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:include filename="diff_drive.xacro"/>

  <xacro:property name="L1" value="0.560"/>
  <xacro:property name="L2" value="0.440"/>
  <xacro:property name="L3" value="0.230"/>
  <xacro:property name="L4" value="0.182"/>
  <xacro:property name="L5" value="0.168"/>
  <xacro:property name="deg" value="${pi/180}"/>
  <xacro:property name="joint_speed" value="1.5"/>  <!-- [rad/s] -->

  <xacro:diff_drive wheel_radius="${L5}" wheel_separation="${L1}" wheel_width="0.06"
                    chassis_length="0.75" chassis_width="0.48" chassis_height="0.12"
                    chassis_x="0.15" chassis_z="0.05"
                    caster_x="0.48" caster_radius="0.06" chassis_rgba="0.2 0.2 0.25 1"/>

  <material name="seat_material"><color rgba="0.1 0.2 0.45 1"/></material>
  <material name="arm_material"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="joint_material"><color rgba="0.9 0.5 0.1 1"/></material>

  <!-- seat and backrest, so the wheelchair reads as one -->
  <joint name="seat_joint" type="fixed">
    <parent link="base_link"/>
    <child link="seat_link"/>
    <origin xyz="0.12 0 0.32" rpy="0 0 0"/>
  </joint>
  <link name="seat_link">
    <visual>
      <geometry><box size="0.46 0.44 0.08"/></geometry>
      <material name="seat_material"/>
    </visual>
    <visual>
      <origin xyz="-0.23 0 0.28" rpy="0 -0.15 0"/>
      <geometry><box size="0.06 0.44 0.5"/></geometry>
      <material name="seat_material"/>
    </visual>
  </link>

  <joint name="arm_mount_joint" type="fixed">
    <parent link="base_link"/>
    <child link="arm_base_link"/>
    <origin xyz="${L2} ${L3} ${L4}" rpy="0 0 0"/>
  </joint>
  <link name="arm_base_link">
    <visual>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.18"/></geometry>
      <material name="arm_material"/>
    </visual>
  </link>

  <!--
    D-H joint i (parent frame i-1 -> frame i) and the visual of link i: a joint housing
    along z_i, and a segment from origin i toward origin i+1, whose offset in frame i is
    d_{i+1} (0, -sin alpha_i, cos alpha_i).
  -->
  <xacro:macro name="mdh_joint" params="i parent alpha d lower upper next_alpha next_d">
    <joint name="joint_${i}" type="revolute">
      <parent link="${parent}"/>
      <child link="link_${i}"/>
      <origin xyz="0 ${-d*sin(alpha)} ${d*cos(alpha)}" rpy="${alpha} 0 0"/>
      <axis xyz="0 0 1"/>
      <limit lower="${lower}" upper="${upper}" effort="100" velocity="${joint_speed}"/>
    </joint>
    <link name="link_${i}">
      <visual>
        <geometry><cylinder radius="0.045" length="0.09"/></geometry>
        <material name="joint_material"/>
      </visual>
      <xacro:if value="${next_d > 0}">
        <visual>
          <origin xyz="0 ${-next_d*sin(next_alpha)/2} ${next_d*cos(next_alpha)/2}"
                  rpy="${next_alpha} 0 0"/>
          <geometry><cylinder radius="0.03" length="${next_d}"/></geometry>
          <material name="arm_material"/>
        </visual>
      </xacro:if>
    </link>
  </xacro:macro>

  <!-- Modified D-H table (SPEC section 3): alpha_{i-1} [rad], d_i [m] -->
  <xacro:property name="d1" value="0.10972"/>
  <xacro:property name="d2" value="0.11866"/>
  <xacro:property name="d3" value="0.49967"/>
  <xacro:property name="d4" value="0.12178"/>
  <xacro:property name="d5" value="0.23567"/>
  <xacro:property name="d6" value="0.0"/>
  <xacro:property name="d7" value="0.27668"/>

  <xacro:mdh_joint i="1" parent="arm_base_link" alpha="${-90*deg}" d="${d1}"
                   lower="${-170*deg}" upper="${170*deg}" next_alpha="${90*deg}" next_d="${d2}"/>
  <xacro:mdh_joint i="2" parent="link_1" alpha="${90*deg}" d="${d2}"
                   lower="${-170*deg}" upper="${170*deg}" next_alpha="${-90*deg}" next_d="${d3}"/>
  <xacro:mdh_joint i="3" parent="link_2" alpha="${-90*deg}" d="${d3}"
                   lower="${-170*deg}" upper="${170*deg}" next_alpha="${90*deg}" next_d="${d4}"/>
  <xacro:mdh_joint i="4" parent="link_3" alpha="${90*deg}" d="${d4}"
                   lower="${-170*deg}" upper="${170*deg}" next_alpha="${-90*deg}" next_d="${d5}"/>
  <xacro:mdh_joint i="5" parent="link_4" alpha="${-90*deg}" d="${d5}"
                   lower="${-170*deg}" upper="${170*deg}" next_alpha="${90*deg}" next_d="${d6}"/>
  <xacro:mdh_joint i="6" parent="link_5" alpha="${90*deg}" d="${d6}"
                   lower="${-100*deg}" upper="${100*deg}" next_alpha="${-90*deg}" next_d="${d7}"/>
  <xacro:mdh_joint i="7" parent="link_6" alpha="${-90*deg}" d="${d7}"
                   lower="${-200*deg}" upper="${200*deg}" next_alpha="0" next_d="0"/>

  <joint name="ee_joint" type="fixed">
    <parent link="link_7"/>
    <child link="ee_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="ee_link">
    <visual>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.05 0.12 0.08"/></geometry>
      <material name="joint_material"/>
    </visual>
  </link>
</robot>
