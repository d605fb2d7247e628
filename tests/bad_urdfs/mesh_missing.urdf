<?xml version="1.0"?>
<!-- defect: a mesh file that does not exist -->
<robot name="thumb">
  <link name="palm"/>
  <joint name="thumb_mcp" type="revolute">
    <parent link="palm"/>
    <child link="thumb_proximal"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0.7853981633974483"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5707963267948966" effort="0.5" velocity="10.0"/>
  </joint>
  <link name="thumb_proximal">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.01457698991265664"/>
      <inertia ixx="7.288494956328321e-07" ixy="0" ixz="0" iyy="2.3080234028373015e-06" iyz="0" izz="2.3080234028373015e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.02 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><mesh filename="no_such_finger.stl"/></geometry>
    </visual>
  </link>
  <joint name="thumb_ip" type="revolute">
    <parent link="thumb_proximal"/>
    <child link="thumb_distal"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.3962634015954636" upper="0" effort="0.5" velocity="10.0"/>
  </joint>
  <link name="thumb_distal">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.01457698991265664"/>
      <inertia ixx="7.288494956328321e-07" ixy="0" ixz="0" iyy="2.3080234028373015e-06" iyz="0" izz="2.3080234028373015e-06"/>
    </inertial>
  </link>
  <joint name="thumb_tip_joint" type="fixed">
    <parent link="thumb_distal"/>
    <child link="thumb_tip"/>
    <origin xyz="0.04 0 0" rpy="0 0 0"/>
  </joint>
  <link name="thumb_tip"/>
</robot>
