
<robot name="arm6">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.01 0.02 0.1" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0.0005" iyy="0.03" iyz="0.0002" izz="0.015"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.15 0.0 0.02" rpy="0 0 0"/><mass value="1.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0.001" iyy="0.04" iyz="0" izz="0.04"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.0 0.0 0.1" rpy="0.3 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0.0001" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial></link>
  <link name="l4"><inertial><origin xyz="0.0 0.05 0.0" rpy="0 0 0"/><mass value="0.8"/>
    <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.002" iyz="0.0001" izz="0.004"/></inertial></link>
  <link name="l5"><inertial><origin xyz="0.02 0.0 0.03" rpy="0 0.5 0"/><mass value="0.6"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial></link>
  <link name="l6"><inertial><origin xyz="0.0 0.0 0.04" rpy="0 0 0"/><mass value="0.3"/>
    <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0003"/></inertial></link>
  <link name="tool"><inertial><origin xyz="0 0 0.05"/><mass value="0.4"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0005"/></inertial></link>
  <link name="side"><inertial><origin xyz="0.03 0 0"/><mass value="0.2"/>
    <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0.03 0.15" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="2"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/><axis xyz="0 0 1"/><limit lower="0" upper="0.3" effort="100" velocity="1"/></joint>
  <joint name="j4" type="continuous"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.0 0.02 0.25" rpy="-0.4 0.2 0"/><axis xyz="0.6 0 0.8"/></joint>
  <joint name="j5" type="revolute"><parent link="l4"/><child link="l5"/>
    <origin xyz="0 0.1 0" rpy="0 0 -1.5707963267948966"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="50" velocity="3"/></joint>
  <joint name="j6" type="revolute"><parent link="l5"/><child link="l6"/>
    <origin xyz="0.02 0 0.08" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="20" velocity="3"/></joint>
  <joint name="tool_fixed" type="fixed"><parent link="l6"/><child link="tool"/><origin xyz="0 0 0.06" rpy="0 0 0.785"/></joint>
  <joint name="side_lock" type="revolute"><parent link="l4"/><child link="side"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
