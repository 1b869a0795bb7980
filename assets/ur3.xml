<!--
UR3 (CB3) arm with a flange-mounted wrist camera, on a table, built from primitives.

Kinematics: standard Denavit-Hartenberg table of the UR3,
    i   a_i [m]    d_i [m]   alpha_i
    1   0          0.1519    pi/2
    2  -0.24365    0         0
    3  -0.21325    0         0
    4   0          0.11235   pi/2
    5   0          0.08535  -pi/2
    6   0          0.0819    0
Body "base" is DH frame 0 (on the mounting face, z up). Every link body i carries
joint i about its own z axis and its frame is DH frame i-1 turned by theta_i, so a child
body sits at pos = (a_i, 0, d_i), quat = Rx(alpha_i) and the joint angle equals the DH
theta with no offset. Body "flange" is DH frame 6 (the tool flange, z out of the face).

Wrist camera: body "camera_mount" (and site "camera_site") is the camera's OpenCV frame
(x right, y down, z along the optical axis), axes parallel to the flange frame, origin at
(0, -0.04, 0.06) m in the flange frame: 60 mm out along the tool axis, 40 mm off it.
The camera itself (its intrinsics) is added at scene assembly, not here.

Dynamics: link masses 2, 3.42, 1.26, 0.8, 0.8, 0.35 kg; centres of mass at the positions
the manufacturer lists in each link's DH frame ([0,-0.02,0], [0.13,0,0.1157],
[0.05,0,0.0238], [0,0,0.01], [0,0,0.01], [0,0,-0.02] m), re-expressed in the body frame.
Inertias are those of solid cylinders about the centre of mass, axis along the link:
    link        r [m]   L [m]   axis (body frame)
    shoulder    0.045   0.12    z
    upper arm   0.040   0.28    x
    forearm     0.035   0.24    x
    wrist 1     0.032   0.09    y
    wrist 2     0.032   0.09    y
    wrist 3     0.032   0.04    z
(I_axis = m r^2 / 2, I_perp = m (3 r^2 + L^2) / 12.) The camera and bracket add 0.08 kg.

Actuation: one velocity servo per joint (force = kv (ctrl - qdot)), ctrl limited to the
joint speed limits (180 deg/s base, shoulder, elbow; 360 deg/s wrists), force limited to
the joint efforts (56, 56, 28, 12, 12, 12 N m). Gravity compensation is on for every
link and is routed through the actuators (actuatorgravcomp), so the effort limits bound
servo plus gravity torque. Joint damping and armature (reflected rotor inertia) are
small. The implicitfast integrator keeps the stiff velocity loop stable at 2 ms while
the force is inside its limit; a clipped force is integrated explicitly, which is stable
only while kv dt / I < 2 (I: the joint's smallest inertia about its axis, about 0.14 kg m^2
for the base, shoulder and elbow, 0.020-0.030 for the wrists). So the wrists' gain is
kv = 18 (kv dt / I <= 1.8; their velocity loop's time constant is still 1-2 ms), the
others' kv = 100 (at most 1.4): a clipped wrist no longer chatters between its limits.

World: the table top is the plane z = 0; the floor is 0.75 m below it. The scene
statistics are fixed, so the renderer's near clipping plane stays at 18 mm.
-->
<mujoco model="ur3">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <!-- Fixed scene size: MuJoCo scales the render clipping planes by the extent
       (znear = 0.01 extent = 18 mm, zfar = 50 extent), so bodies added far away (e.g.
       parked markers) must not move the near plane. -->
  <statistic center="0.25 0 0" extent="1.8"/>

  <custom>
    <!-- Joint speed limits (rad/s), in joint order; read by ibvs_sim.sim.ur3. -->
    <numeric name="joint_speed_limits"
             data="3.141592653589793 3.141592653589793 3.141592653589793 6.283185307179586 6.283185307179586 6.283185307179586"/>
    <!-- Joint acceleration limits (rad/s^2) of the velocity commands, in joint order: the
         IK and the joint-aware controllers keep |qd(k) - qd(k-1)| <= a Ts. 15 rad/s^2 is
         above what the camera's 0.6 m/s^2 asks of any joint away from singularities (at
         most 9.2 rad/s^2, the elbow, in Test 1), so it binds only where the Jacobian
         changes fast. -->
    <numeric name="joint_accel_limits" data="15 15 15 15 15 15"/>
  </custom>

  <asset>
    <material name="ur_blue" rgba="0.35 0.62 0.82 1" specular="0.2" shininess="0.3"/>
    <material name="ur_grey" rgba="0.78 0.79 0.80 1" specular="0.3" shininess="0.4"/>
    <material name="ur_dark" rgba="0.22 0.23 0.25 1" specular="0.1" shininess="0.2"/>
    <material name="cam_black" rgba="0.08 0.08 0.09 1" specular="0.1"/>
    <material name="table_top" rgba="0.52 0.45 0.37 1" specular="0.0" shininess="0.0"/>
    <material name="table_leg" rgba="0.30 0.30 0.32 1" specular="0.1"/>
    <material name="floor" rgba="0.33 0.35 0.38 1" specular="0.0"/>
  </asset>

  <default>
    <default class="ur3">
      <joint axis="0 0 1" range="-6.283185307179586 6.283185307179586" damping="0.1"
             armature="0.1" actuatorgravcomp="true"/>
      <!-- Arm geoms collide with the table and floor (bit 1) but not with each other. -->
      <geom contype="2" conaffinity="1" group="2" material="ur_grey"/>
      <velocity kv="100"/>
      <default class="size3">
        <joint actuatorfrcrange="-56 56"/>
        <velocity ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-56 56"/>
      </default>
      <default class="size2">
        <joint actuatorfrcrange="-28 28" armature="0.05"/>
        <velocity ctrlrange="-3.141592653589793 3.141592653589793" forcerange="-28 28"/>
      </default>
      <default class="size1">
        <joint actuatorfrcrange="-12 12" armature="0.02"/>
        <velocity kv="18" ctrlrange="-6.283185307179586 6.283185307179586" forcerange="-12 12"/>
      </default>
      <default class="blue">
        <geom material="ur_blue"/>
      </default>
      <default class="dark">
        <geom material="ur_dark"/>
      </default>
    </default>
    <default class="world">
      <geom contype="1" conaffinity="2" group="1"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" class="world" type="plane" size="3 3 0.05" pos="0 0 -0.75" material="floor"/>
    <geom name="table_top" class="world" type="box" size="0.55 0.5 0.02" pos="0.25 0 -0.02"
          material="table_top"/>
    <geom name="table_leg_1" class="world" type="box" size="0.025 0.025 0.355" pos="-0.25 -0.45 -0.395"
          material="table_leg"/>
    <geom name="table_leg_2" class="world" type="box" size="0.025 0.025 0.355" pos="-0.25 0.45 -0.395"
          material="table_leg"/>
    <geom name="table_leg_3" class="world" type="box" size="0.025 0.025 0.355" pos="0.75 -0.45 -0.395"
          material="table_leg"/>
    <geom name="table_leg_4" class="world" type="box" size="0.025 0.025 0.355" pos="0.75 0.45 -0.395"
          material="table_leg"/>

    <!-- DH frame 0. Its pose in the world is set at scene assembly. -->
    <body name="base" childclass="ur3">
      <geom name="base_plate" class="dark" type="cylinder" size="0.064 0.005" pos="0 0 0.005"/>
      <geom name="base_housing" type="cylinder" size="0.045 0.04" pos="0 0 0.05"/>
      <geom name="base_cap" class="blue" type="cylinder" size="0.046 0.006" pos="0 0 0.084"/>

      <body name="shoulder_link" gravcomp="1">
        <inertial pos="0 0 0.1319" mass="2.0" diaginertia="0.003413 0.003413 0.002025"/>
        <joint name="shoulder_pan" class="size3"/>
        <geom name="shoulder_column" type="cylinder" size="0.045 0.033" pos="0 0 0.123"/>
        <geom name="shoulder_housing" class="blue" type="cylinder" size="0.046 0.06"
              pos="0 -0.01 0.1519" quat="0.7071067811865476 0.7071067811865476 0 0"/>

        <!-- DH frame 1, turned by the shoulder lift angle: z is the shoulder axis. -->
        <body name="upper_arm_link" pos="0 0 0.1519" quat="0.7071067811865476 0.7071067811865476 0 0"
              gravcomp="1">
          <inertial pos="-0.11365 0 0.1157" mass="3.42" diaginertia="0.002736 0.02371 0.02371"/>
          <joint name="shoulder_lift" class="size3"/>
          <geom name="shoulder_cap" class="blue" type="cylinder" size="0.046 0.03" pos="0 0 0.1"/>
          <geom name="upper_arm_tube" type="capsule" size="0.034" fromto="-0.03 0 0.1198 -0.215 0 0.1198"/>
          <geom name="elbow_housing" class="blue" type="cylinder" size="0.04 0.055"
                pos="-0.24365 0 0.085"/>

          <!-- DH frame 2, turned by the elbow angle. -->
          <body name="forearm_link" pos="-0.24365 0 0" gravcomp="1">
            <inertial pos="-0.16325 0 0.0238" mass="1.26" diaginertia="0.0007718 0.006434 0.006434"/>
            <joint name="elbow" class="size2"/>
            <geom name="elbow_cap" class="blue" type="cylinder" size="0.038 0.015" pos="0 0 0.015"/>
            <geom name="forearm_tube" type="capsule" size="0.028" fromto="-0.03 0 0.0273 -0.19 0 0.0273"/>
            <geom name="wrist_1_housing" class="blue" type="cylinder" size="0.032 0.04"
                  pos="-0.21325 0 0.035"/>

            <!-- DH frame 3, turned by the wrist 1 angle. -->
            <body name="wrist_1_link" pos="-0.21325 0 0" gravcomp="1">
              <inertial pos="0 -0.01 0.11235" mass="0.8" diaginertia="0.0007448 0.0004096 0.0007448"/>
              <joint name="wrist_1" class="size1"/>
              <geom name="wrist_1_column" type="cylinder" size="0.030 0.022" pos="0 0 0.097"/>
              <geom name="wrist_2_housing" class="blue" type="cylinder" size="0.032 0.035"
                    pos="0 -0.01 0.11235" quat="0.7071067811865476 0.7071067811865476 0 0"/>

              <!-- DH frame 4, turned by the wrist 2 angle. -->
              <body name="wrist_2_link" pos="0 0 0.11235" quat="0.7071067811865476 0.7071067811865476 0 0"
                    gravcomp="1">
                <inertial pos="0 0.01 0.08535" mass="0.8" diaginertia="0.0007448 0.0004096 0.0007448"/>
                <joint name="wrist_2" class="size1"/>
                <geom name="wrist_2_column" type="cylinder" size="0.030 0.02" pos="0 0 0.065"/>
                <geom name="wrist_3_housing" class="blue" type="cylinder" size="0.032 0.035"
                      pos="0 0.01 0.08535" quat="0.7071067811865476 -0.7071067811865476 0 0"/>

                <!-- DH frame 5, turned by the wrist 3 angle. -->
                <body name="wrist_3_link" pos="0 0 0.08535" quat="0.7071067811865476 -0.7071067811865476 0 0"
                      gravcomp="1">
                  <inertial pos="0 0 0.0619" mass="0.35" diaginertia="0.0001363 0.0001363 0.0001792"/>
                  <!-- the UR3's tool joint turns without end (UR3 data sheet: infinite rotation) -->
                  <joint name="wrist_3" class="size1" limited="false"/>
                  <geom name="wrist_3_column" type="cylinder" size="0.030 0.019" pos="0 0 0.057"/>
                  <geom name="flange_disc" class="dark" type="cylinder" size="0.0315 0.003" pos="0 0 0.0789"/>

                  <!-- DH frame 6: the tool flange. -->
                  <body name="flange" pos="0 0 0.0819">
                    <site name="flange_site" size="0.005" rgba="1 0.5 0 1" group="4"/>
                    <!-- Camera bracket (mass and geometry): plate from the flange face to the camera. -->
                    <body name="camera_bracket" gravcomp="1">
                      <inertial pos="0 -0.025 0.02" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
                      <geom name="camera_bracket" class="dark" type="box" size="0.02 0.027 0.0175"
                            pos="0 -0.025 0.0175"/>
                    </body>
                    <!-- Camera optical (OpenCV) frame: 0.06 m along the tool z, 0.04 m along -y. -->
                    <body name="camera_mount" pos="0 -0.04 0.06" gravcomp="1">
                      <inertial pos="0 0 -0.0125" mass="0.07" diaginertia="5e-5 1e-5 5e-5"/>
                      <site name="camera_site" size="0.004" rgba="0 1 0 1" group="4"/>
                      <geom name="camera_housing" type="box" size="0.045 0.0125 0.0125" pos="0 0 -0.0135"
                            material="cam_black"/>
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
    <velocity name="shoulder_pan" joint="shoulder_pan" class="size3"/>
    <velocity name="shoulder_lift" joint="shoulder_lift" class="size3"/>
    <velocity name="elbow" joint="elbow" class="size2"/>
    <velocity name="wrist_1" joint="wrist_1" class="size1"/>
    <velocity name="wrist_2" joint="wrist_2" class="size1"/>
    <velocity name="wrist_3" joint="wrist_3" class="size1"/>
  </actuator>
</mujoco>
