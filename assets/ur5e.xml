<!--
UR5e with a flange-mounted wrist camera, on a table, built from primitives.
Written by tools/make_arm_mjcf.py from the maker's standard DH table
(ibvs_sim/sim/dh_tables.py); edit the table or the tool, not this file.
    i   a [m]      d [m]      alpha [rad]
    1    0.0000    0.1625    1.570796
    2   -0.4250    0.0000    0.000000
    3   -0.3922    0.0000    0.000000
    4    0.0000    0.1333    1.570796
    5    0.0000    0.0997   -1.570796
    6    0.0000    0.0996    0.000000
Body "base" is DH frame 0 (the mounting face, z up). Every link body carries its joint
about its own z axis; the joint angle is the DH theta with no offset (the maker's
convention). Body "flange" is the tool flange (z out of the face).

Wrist camera: body "camera_mount" (site "camera_site") is the camera's OpenCV frame, axes
parallel to the flange's, at (0, -0.04, 0.06) m in the flange frame, as on the UR3.

Limits: joint ranges, speeds and torques from the maker's data; accelerations:
UR publishes no joint acceleration limit; 15 rad/s^2 as on the UR3. One velocity servo per joint (kv 382.0 560.0 460.0 57.0 49.0 45.0: kv dt / I <= 1.8 for the
smallest joint inertia I met), ctrl limited to the speed limits, force to the torques;
gravity compensation through the actuators. Arm geoms collide with the table and floor,
not with each other. World: the table top is z = 0, the floor 0.75 m below.
-->
<mujoco model="ur5e">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <statistic center="0.25 0 0" extent="1.8"/>
  <custom>
    <numeric name="joint_speed_limits" data="3.141592653589793 3.141592653589793 3.141592653589793 3.141592653589793 3.141592653589793 3.141592653589793"/>
    <numeric name="joint_accel_limits" data="15.0 15.0 15.0 15.0 15.0 15.0"/>
  </custom>
  <asset>
    <material name="arm" rgba="0.35 0.62 0.82 1" specular="0.3" shininess="0.4"/>
    <material name="arm_accent" rgba="0.22 0.23 0.25 1" specular="0.1" shininess="0.2"/>
    <material name="cam_black" rgba="0.08 0.08 0.09 1" specular="0.1"/>
    <material name="table_top" rgba="0.52 0.45 0.37 1" specular="0.0" shininess="0.0"/>
    <material name="table_leg" rgba="0.30 0.30 0.32 1" specular="0.1"/>
    <material name="floor" rgba="0.33 0.35 0.38 1" specular="0.0"/>
  </asset>
  <default>
    <default class="arm">
      <joint axis="0 0 1" damping="0.1" actuatorgravcomp="true"/>
      <geom contype="2" conaffinity="1" group="2" material="arm"/>
      <default class="accent"><geom material="arm_accent"/></default>
    </default>
    <default class="world"><geom contype="1" conaffinity="2" group="1"/></default>
  </default>
  <worldbody>
    <geom name="floor" class="world" type="plane" size="3 3 0.05" pos="0 0 -0.75" material="floor"/>
    <geom name="table_top" class="world" type="box" size="0.55 0.5 0.02" pos="0.25 0 -0.02" material="table_top"/>
    <geom name="table_leg_1" class="world" type="box" size="0.025 0.025 0.355" pos="-0.25 -0.45 -0.395" material="table_leg"/>
    <geom name="table_leg_2" class="world" type="box" size="0.025 0.025 0.355" pos="-0.25 0.45 -0.395" material="table_leg"/>
    <geom name="table_leg_3" class="world" type="box" size="0.025 0.025 0.355" pos="0.75 -0.45 -0.395" material="table_leg"/>
    <geom name="table_leg_4" class="world" type="box" size="0.025 0.025 0.355" pos="0.75 0.45 -0.395" material="table_leg"/>
    <body name="base" childclass="arm">
      <geom name="base_plate" class="accent" type="cylinder" size="0.06999999999999999 0.005" pos="0 0 0.005"/>
      <body name="link1" pos="0 0 0" quat="1.0 0 0 0" gravcomp="1">
        <inertial pos="0 0 0.12187500000000001" mass="3.761" diaginertia="0.011661058854166668 0.011661058854166668 0.0067698"/>
        <joint name="shoulder_pan" range="-6.283185307179586 6.283185307179586" armature="0.2" actuatorfrcrange="-150.0 150.0"/>
        <geom name="link1_housing" class="accent" type="cylinder" size="0.06 0.054" pos="0 0 0.064"/>
        <geom name="link1_link_0" type="capsule" size="0.045" fromto="0 0 0.055 0 0 0.1625"/>
        <body name="link2" pos="0 0 0.1625" quat="0.7071067811865476 0.7071067811865475 0 0" gravcomp="1">
          <inertial pos="-0.10625 0 0" mass="8.058" diaginertia="0.12738354999999998 0.12738354999999998 0.012187725"/>
          <joint name="shoulder_lift" range="-6.283185307179586 6.283185307179586" armature="0.2" actuatorfrcrange="-150.0 150.0"/>
          <geom name="link2_housing" class="accent" type="cylinder" size="0.055 0.0495"/>
          <geom name="link2_link_1" type="capsule" size="0.04125" fromto="0 0 0 -0.425 0 0"/>
          <body name="link3" pos="-0.425 0 0" quat="1.0 0 0 0" gravcomp="1">
            <inertial pos="-0.09805 0 0" mass="2.846" diaginertia="0.03792196338666667 0.03792196338666667 0.002881575"/>
            <joint name="elbow" range="-6.283185307179586 6.283185307179586" armature="0.1" actuatorfrcrange="-150.0 150.0"/>
            <geom name="link3_housing" class="accent" type="cylinder" size="0.045 0.0405"/>
            <geom name="link3_link_1" type="capsule" size="0.03375" fromto="0 0 0 -0.3922 0 0"/>
            <body name="link4" pos="-0.3922 0 0" quat="1.0 0 0 0" gravcomp="1">
              <inertial pos="0 0 0.09997500000000001" mass="1.37" diaginertia="0.0025231849416666664 0.0025231849416666664 0.0009891400000000001"/>
              <joint name="wrist_1" range="-6.283185307179586 6.283185307179586" armature="0.05" actuatorfrcrange="-28.0 28.0"/>
              <geom name="link4_housing" class="accent" type="cylinder" size="0.038 0.0342"/>
              <geom name="link4_link_0" type="capsule" size="0.028499999999999998" fromto="0 0 0 0 0 0.1333"/>
              <body name="link5" pos="0 0 0.1333" quat="0.7071067811865476 0.7071067811865475 0 0" gravcomp="1">
                <inertial pos="0 0 0.074775" mass="1.3" diaginertia="0.0015461430833333331 0.0015461430833333331 0.0009386"/>
                <joint name="wrist_2" range="-6.283185307179586 6.283185307179586" armature="0.05" actuatorfrcrange="-28.0 28.0"/>
                <geom name="link5_housing" class="accent" type="cylinder" size="0.038 0.0342"/>
                <geom name="link5_link_0" type="capsule" size="0.028499999999999998" fromto="0 0 0 0 0 0.0997"/>
                <body name="link6" pos="0 0 0.0997" quat="0.7071067811865476 -0.7071067811865475 0 0" gravcomp="1">
                  <inertial pos="0 0 0.07469999999999999" mass="0.365" diaginertia="0.00043350320000000003 0.00043350320000000003 0.00026353"/>
                  <joint name="wrist_3" range="-6.283185307179586 6.283185307179586" armature="0.05" actuatorfrcrange="-28.0 28.0"/>
                  <geom name="link6_housing" class="accent" type="cylinder" size="0.038 0.0342"/>
                  <geom name="link6_link_0" type="capsule" size="0.028499999999999998" fromto="0 0 0 0 0 0.0996"/>
                  <body name="flange" pos="0 0 0.0996" quat="1.0 0 0 0">
                    <site name="flange_site" size="0.005" rgba="1 0.5 0 1" group="4"/>
                    <geom name="flange_disc" class="accent" type="cylinder" size="0.0315 0.003" pos="0 0 -0.003"/>
                    <body name="camera_bracket" gravcomp="1">
                      <inertial pos="0 -0.025 0.02" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
                      <geom name="camera_bracket" class="accent" type="box" size="0.02 0.027 0.0175" pos="0 -0.025 0.0175"/>
                    </body>
                    <body name="camera_mount" pos="0 -0.04 0.06" gravcomp="1">
                      <inertial pos="0 0 -0.0125" mass="0.07" diaginertia="5e-5 1e-5 5e-5"/>
                      <site name="camera_site" size="0.004" rgba="0 1 0 1" group="4"/>
                      <geom name="camera_housing" type="box" size="0.045 0.0125 0.0125" pos="0 0 -0.0135" material="cam_black"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="shoulder_pan" joint="shoulder_pan" kv="382.0" ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-150.0 150.0"/>
    <velocity name="shoulder_lift" joint="shoulder_lift" kv="560.0" ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-150.0 150.0"/>
    <velocity name="elbow" joint="elbow" kv="460.0" ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-150.0 150.0"/>
    <velocity name="wrist_1" joint="wrist_1" kv="57.0" ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-28.0 28.0"/>
    <velocity name="wrist_2" joint="wrist_2" kv="49.0" ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-28.0 28.0"/>
    <velocity name="wrist_3" joint="wrist_3" kv="45.0" ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-28.0 28.0"/>
  </actuator>
</mujoco>
