<!--
Panda with a flange-mounted wrist camera, on a table, built from primitives.
Written by tools/make_arm_mjcf.py from the maker's modified (Craig) DH table
(ibvs_sim/sim/dh_tables.py); edit the table or the tool, not this file.
    i   a [m]      d [m]      alpha [rad]
    1    0.0000    0.3330    0.000000
    2    0.0000    0.0000   -1.570796
    3    0.0000    0.3160    1.570796
    4    0.0825    0.0000    1.570796
    5   -0.0825    0.3840   -1.570796
    6    0.0000    0.0000    1.570796
    7    0.0880    0.0000    1.570796
Body "base" is DH frame 0 (the mounting face, z up). Every link body carries its joint
about its own z axis; the joint angle is the DH theta with no offset (the maker's
convention). Body "flange" is the tool flange (z out of the face).

Wrist camera: body "camera_mount" (site "camera_site") is the camera's OpenCV frame, axes
parallel to the flange's, at (0, -0.04, 0.06) m in the flange frame, as on the UR3.

Limits: joint ranges, speeds and torques from the maker's data; accelerations:
Franka's joint acceleration limits. One velocity servo per joint (kv 220.0 642.0 181.0 599.0 51.0 65.0 45.0: kv dt / I <= 1.8 for the
smallest joint inertia I met), ctrl limited to the speed limits, force to the torques;
gravity compensation through the actuators. Arm geoms collide with the table and floor,
not with each other. World: the table top is z = 0, the floor 0.75 m below.
-->
<mujoco model="panda">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <statistic center="0.25 0 0" extent="1.8"/>
  <custom>
    <numeric name="joint_speed_limits" data="2.175 2.175 2.175 2.175 2.61 2.61 2.61"/>
    <numeric name="joint_accel_limits" data="15.0 7.5 10.0 12.5 15.0 20.0 20.0"/>
  </custom>
  <asset>
    <material name="arm" rgba="0.92 0.92 0.92 1" specular="0.3" shininess="0.4"/>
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
      <geom name="base_column" type="capsule" size="0.045" fromto="0 0 0.005 0 0 0.333"/>
      <body name="link1" pos="0 0 0.333" quat="1.0 0 0 0" gravcomp="1">
        <inertial pos="0 0 0" mass="4.971" diaginertia="0.0044739 0.0044739 0.0089478"/>
        <joint name="joint1" range="-2.8973 2.8973" armature="0.1" actuatorfrcrange="-87.0 87.0"/>
        <geom name="link1_housing" class="accent" type="cylinder" size="0.06 0.054"/>
        <body name="link2" pos="0 0 0" quat="0.7071067811865476 -0.7071067811865475 0 0" gravcomp="1">
          <inertial pos="0 -0.079 0" mass="0.647" diaginertia="0.005966202666666667 0.005966202666666667 0.0011646"/>
          <joint name="joint2" range="-1.7628 1.7628" armature="0.1" actuatorfrcrange="-87.0 87.0"/>
          <geom name="link2_housing" class="accent" type="cylinder" size="0.06 0.054"/>
          <geom name="link2_link_1" type="capsule" size="0.045" fromto="0 0 0 0 -0.316 0"/>
          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865475 0 0" gravcomp="1">
            <inertial pos="0.061875 0 0" mass="3.229" diaginertia="0.0042733796874999995 0.0042733796874999995 0.0048838625"/>
            <joint name="joint3" range="-2.8973 2.8973" armature="0.1" actuatorfrcrange="-87.0 87.0"/>
            <geom name="link3_housing" class="accent" type="cylinder" size="0.055 0.0495"/>
            <geom name="link3_link_0" type="capsule" size="0.04125" fromto="0 0 0 0.0825 0 0"/>
            <body name="link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865475 0 0" gravcomp="1">
              <inertial pos="-0.061875 0.096 0" mass="3.588" diaginertia="0.06778247775 0.06778247775 0.0054268499999999996"/>
              <joint name="joint4" range="-3.0718 -0.0698" armature="0.1" actuatorfrcrange="-87.0 87.0"/>
              <geom name="link4_housing" class="accent" type="cylinder" size="0.055 0.0495"/>
              <geom name="link4_link_0" type="capsule" size="0.04125" fromto="0 0 0 -0.0825 0 0"/>
              <geom name="link4_link_1" type="capsule" size="0.04125" fromto="-0.0825 0 0 -0.0825 0.384 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865475 0 0" gravcomp="1">
                <inertial pos="0 0 0" mass="1.226" diaginertia="0.0007662500000000001 0.0007662500000000001 0.0015325000000000002"/>
                <joint name="joint5" range="-2.8973 2.8973" armature="0.05" actuatorfrcrange="-12.0 12.0"/>
                <geom name="link5_housing" class="accent" type="cylinder" size="0.05 0.045000000000000005"/>
                <body name="link6" pos="0 0 0" quat="0.7071067811865476 0.7071067811865475 0 0" gravcomp="1">
                  <inertial pos="0.066 0 0" mass="1.667" diaginertia="0.0019196894166666663 0.0019196894166666663 0.0016878375"/>
                  <joint name="joint6" range="-0.0175 3.7525" armature="0.05" actuatorfrcrange="-12.0 12.0"/>
                  <geom name="link6_housing" class="accent" type="cylinder" size="0.045 0.0405"/>
                  <geom name="link6_link_0" type="capsule" size="0.03375" fromto="0 0 0 0.088 0 0"/>
                  <body name="link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865475 0 0" gravcomp="1">
                    <inertial pos="0 0 0.08025" mass="0.736" diaginertia="0.0009966053333333332 0.0009966053333333332 0.0005888"/>
                    <joint name="joint7" range="-2.8973 2.8973" armature="0.05" actuatorfrcrange="-12.0 12.0"/>
                    <geom name="link7_housing" class="accent" type="cylinder" size="0.04 0.036000000000000004"/>
                    <geom name="link7_link_0" type="capsule" size="0.03" fromto="0 0 0 0 0 0.107"/>
                    <body name="flange" pos="0 0 0.107">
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
    </body>
  </worldbody>
  <actuator>
    <velocity name="joint1" joint="joint1" kv="220.0" ctrlrange="-2.175 2.175" forcerange="-87.0 87.0"/>
    <velocity name="joint2" joint="joint2" kv="642.0" ctrlrange="-2.175 2.175" forcerange="-87.0 87.0"/>
    <velocity name="joint3" joint="joint3" kv="181.0" ctrlrange="-2.175 2.175" forcerange="-87.0 87.0"/>
    <velocity name="joint4" joint="joint4" kv="599.0" ctrlrange="-2.175 2.175" forcerange="-87.0 87.0"/>
    <velocity name="joint5" joint="joint5" kv="51.0" ctrlrange="-2.61 2.61" forcerange="-12.0 12.0"/>
    <velocity name="joint6" joint="joint6" kv="65.0" ctrlrange="-2.61 2.61" forcerange="-12.0 12.0"/>
    <velocity name="joint7" joint="joint7" kv="45.0" ctrlrange="-2.61 2.61" forcerange="-12.0 12.0"/>
  </actuator>
</mujoco>
