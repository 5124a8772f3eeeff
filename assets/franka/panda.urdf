<?xml version="1.0"?>
<!--
  Franka Emika Panda with the Franka Hand, for VOLT-rs's rapier simulation.

  Written for this project from public facts (../shared/REFERENCE.md §5):
  - Joint origins come from the modified-DH table (Craig): a joint with (a, d, alpha) sits at
    xyz = (a, -d sin(alpha), d cos(alpha)), rpy = (alpha, 0, 0) in its parent link's frame, and
    turns about its own z axis. The flange is 0.107 m along link 7's z; the hand is fixed to the
    flange turned -pi/4 about z; the tool centre point (panda_tcp) is 0.1034 m along the hand's z.
  - Link masses and centres of mass are the identified values published by Gaz et al., "Dynamic
    Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using
    Penalty-Based Optimization" (IEEE RA-L 2019). The inertia tensors are diagonal and
    approximate: each link as a solid cylinder of that mass and roughly its size. They only shape
    the dynamics the joint motors work against.
  - Joint limits (position, velocity, torque) are the Panda's datasheet values.
  - Collision shapes are on the hand and the finger pads only: the tasks never bring the arm's
    links into contact, and fewer shapes keep the 1 kHz simulation fast. Visual shapes are rough
    cylinders and boxes for the renderer.
-->
<robot name="panda">
  <link name="panda_link0">
    <inertial><origin xyz="-0.041 0 0.05"/><mass value="2.92"/>
      <inertia ixx="0.0088" iyy="0.0088" izz="0.0053" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="-0.03 0 0.07"/><geometry><cylinder radius="0.08" length="0.14"/></geometry></visual>
  </link>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/><child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <link name="panda_link1">
    <inertial><origin xyz="0.003875 0.002081 -0.04762"/><mass value="4.970684"/>
      <inertia ixx="0.0703" iyy="0.0703" izz="0.0091" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.1"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></visual>
  </link>

  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/><child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87"/>
  </joint>
  <link name="panda_link2">
    <inertial><origin xyz="-0.003141 -0.02872 0.003495"/><mass value="0.646926"/>
      <inertia ixx="0.0080" iyy="0.0028" izz="0.0080" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 -0.08 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.06" length="0.16"/></geometry></visual>
  </link>

  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/><child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <link name="panda_link3">
    <inertial><origin xyz="0.027518 0.039252 -0.066502"/><mass value="3.228604"/>
      <inertia ixx="0.0375" iyy="0.0375" izz="0.0108" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.07"/><geometry><cylinder radius="0.06" length="0.14"/></geometry></visual>
  </link>

  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/><child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87"/>
  </joint>
  <link name="panda_link4">
    <inertial><origin xyz="-0.05317 0.104419 0.027454"/><mass value="3.587895"/>
      <inertia ixx="0.0416" iyy="0.0120" izz="0.0416" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="-0.04 0.1 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></visual>
  </link>

  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/><child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <link name="panda_link5">
    <inertial><origin xyz="-0.011953 0.041065 -0.038437"/><mass value="1.225946"/>
      <inertia ixx="0.0300" iyy="0.0300" izz="0.0022" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.04 -0.12"/><geometry><cylinder radius="0.05" length="0.24"/></geometry></visual>
  </link>

  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/><child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12"/>
  </joint>
  <link name="panda_link6">
    <inertial><origin xyz="0.060149 -0.014117 -0.010517"/><mass value="1.666555"/>
      <inertia ixx="0.0040" iyy="0.0040" izz="0.0021" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.04 0 0"/><geometry><cylinder radius="0.05" length="0.1"/></geometry></visual>
  </link>

  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/><child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <link name="panda_link7">
    <inertial><origin xyz="0.010517 -0.004252 0.061597"/><mass value="0.735522"/>
      <inertia ixx="0.0012" iyy="0.0012" izz="0.0009" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.045" length="0.1"/></geometry></visual>
  </link>

  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link7"/><child link="panda_hand"/>
    <origin xyz="0 0 0.107" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="panda_hand">
    <inertial><origin xyz="0 0 0.03"/><mass value="0.73"/>
      <inertia ixx="0.0025" iyy="0.0003" izz="0.0025" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><box size="0.04 0.2 0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0.03"/><geometry><box size="0.04 0.2 0.06"/></geometry></collision>
  </link>

  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_hand"/><child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" velocity="0.2" effort="70"/>
  </joint>
  <link name="panda_leftfinger">
    <inertial><origin xyz="0 0.005 0.045"/><mass value="0.015"/>
      <inertia ixx="2.3e-6" iyy="2.3e-6" izz="3e-7" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.005 0.045"/><geometry><box size="0.02 0.01 0.045"/></geometry></visual>
    <collision><origin xyz="0 0.005 0.045"/><geometry><box size="0.02 0.01 0.045"/></geometry></collision>
  </link>

  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_hand"/><child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" velocity="0.2" effort="70"/>
  </joint>
  <link name="panda_rightfinger">
    <inertial><origin xyz="0 -0.005 0.045"/><mass value="0.015"/>
      <inertia ixx="2.3e-6" iyy="2.3e-6" izz="3e-7" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 -0.005 0.045"/><geometry><box size="0.02 0.01 0.045"/></geometry></visual>
    <collision><origin xyz="0 -0.005 0.045"/><geometry><box size="0.02 0.01 0.045"/></geometry></collision>
  </link>

  <joint name="panda_tcp_joint" type="fixed">
    <parent link="panda_hand"/><child link="panda_tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
  <link name="panda_tcp"/>
</robot>
