<!--
  Franka Emika Panda, 7 DOF, torque controlled: a built-in MJCF with primitive geometry only.

  Sources of every parameter set
  ==============================
  * Kinematics: Franka's modified (Craig) Denavit-Hartenberg table from the Franka Control
    Interface documentation ("Robot and interface specifications", Denavit-Hartenberg
    parameters). Row i gives a_{i-1}, d_i, alpha_{i-1}; theta_i = q_i:
        joint  a [m]     d [m]   alpha [rad]
        1      0         0.333   0
        2      0         0       -pi/2
        3      0         0.316   +pi/2
        4      0.0825    0       +pi/2
        5     -0.0825    0.384   -pi/2
        6      0         0       +pi/2
        7      0.088     0       +pi/2
        flange 0         0.107   0
    Each body i sits in body i-1 at pos = (a, -sin(alpha) d, cos(alpha) d) with
    quat = (cos(alpha/2), sin(alpha/2), 0, 0), i.e. RotX(alpha) TransX(a) TransZ(d); the hinge
    turns about the body's z axis. The pos/quat attributes below are those numbers
    (0.70710678 = cos(pi/4) = sin(pi/4)).
  * Link masses, centres of mass and inertia tensors (about the centre of mass, in the link
    frame): the identified, physically feasible values of C. Gaz, M. Cognetti, A. Oliva,
    P. Robuffo Giordano, A. De Luca, "Dynamic Identification of the Franka Emika Panda Robot
    With Retrieval of Feasible Parameters Using Penalty-Based Optimization", IEEE RA-L 4(4),
    2019, as published in franka_ros (franka_description/robots/common/inertial.yaml, whose
    header cites that paper; MuJoCo Menagerie's franka_emika_panda uses the same numbers).
    fullinertia is "Ixx Iyy Izz Ixy Ixz Iyz". No hand: the arm ends at the flange.
  * Joint limits: Franka's published Panda limits (FCI docs, "Limits for Panda"):
    q1, q3, q5, q7 +-2.8973; q2 +-1.7628; q4 [-3.0718, -0.0698]; q6 [-0.0175, 3.7525] rad.
  * Torque limits: 87, 87, 87, 87, 12, 12, 12 N m (same FCI page), as the motors' ctrlrange
    and forcerange.
  * armature 0.1 kg m^2 on every joint: a stand-in for the reflected rotor inertia of the
    drives, the value MuJoCo Menagerie's Panda uses (Drake's franka_description README quotes
    Franka's reflected inertias for the FR3 as 0.21-0.61 kg m^2); it also keeps the light
    wrist joints well conditioned at 1 ms.
  * damping 0.1 N m s/rad on every joint: an assumed small residual viscous friction. The
    real torque interface compensates gravity and friction on the robot side, so the
    controller sees an almost frictionless arm; 0.1 is not an identified value.
  * Geometry (capsules/cylinders) is a rough visual/contact envelope drawn along the DH
    links, not Franka's meshes. Arm geoms have contype=1 conaffinity=0, so the arm never
    collides with itself but does collide with obstacles (conaffinity=1). The floor is
    visual only.
  * Gravity compensation: every link has gravcomp="1" (MuJoCo >= 3), so gravity is cancelled
    exactly as a passive force, outside the motors' limits, like Franka's torque interface
    where the commanded torque is on top of the robot's own gravity compensation.
  * timestep 1 ms (the controllers run at 1 kHz). Semi-implicit Euler integrator: MuJoCo's
    Euler treats joint damping implicitly; it is ~10 % cheaper per step than implicitfast and
    indistinguishable from it here (no stiff velocity-dependent forces).
-->
<mujoco model="panda_builtin">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>

  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="0.1" range="-2.8973 2.8973"/>
      <geom contype="1" conaffinity="0" group="1" rgba="0.92 0.93 0.94 1"/>
      <default class="dark">
        <geom rgba="0.25 0.25 0.27 1"/>
      </default>
      <motor ctrlrange="-87 87" forcerange="-87 87"/>
      <default class="wrist">
        <motor ctrlrange="-12 12" forcerange="-12 12"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.72 0.74 0.76"
      width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
  </asset>

  <worldbody>
    <light name="key" pos="1.2 -1.0 2.5" dir="-0.4 0.35 -1" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor" contype="0" conaffinity="0"/>
    <camera name="overview" pos="1.3 -0.95 1.0" xyaxes="0.59 0.81 0 -0.33 0.24 0.91"/>

    <body name="link0" childclass="panda" gravcomp="1">
      <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974"
        fullinertia="0.00315 0.00388 0.004285 8.2904e-7 0.00015 8.2299e-6"/>
      <geom name="link0_base" class="dark" type="cylinder" fromto="-0.04 0 0 -0.04 0 0.02" size="0.11"/>
      <geom name="link0_column" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.07"/>

      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
          fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <joint name="joint1"/>
        <geom name="link1_body" type="capsule" fromto="0 0 -0.19 0 0 -0.03" size="0.06"/>

        <body name="link2" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
            fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom name="link2_hub" class="dark" type="cylinder" fromto="0 0 -0.065 0 0 0.065" size="0.062"/>
          <geom name="link2_body" type="capsule" fromto="0 0 0 0 -0.19 0" size="0.06"/>

          <body name="link3" pos="0 -0.316 0" quat="0.70710678 0.70710678 0 0" gravcomp="1">
            <inertial mass="3.228604" pos="0.027518 0.039252 -0.066502"
              fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="joint3"/>
            <geom name="link3_body" type="capsule" fromto="0 0 -0.125 0 0 -0.02" size="0.057"/>
            <geom name="link3_elbow" type="capsule" fromto="0 0 0 0.0825 0 0" size="0.055"/>

            <body name="link4" pos="0.0825 0 0" quat="0.70710678 0.70710678 0 0" gravcomp="1">
              <inertial mass="3.587895" pos="-0.05317 0.104419 0.027454"
                fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom name="link4_hub" class="dark" type="cylinder" fromto="0 0 -0.06 0 0 0.06" size="0.058"/>
              <geom name="link4_offset" type="capsule" fromto="0 0 0 -0.0825 0 0" size="0.055"/>
              <geom name="link4_body" type="capsule" fromto="-0.0825 0 0 -0.0825 0.12 0" size="0.055"/>

              <body name="link5" pos="-0.0825 0.384 0" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
                <inertial mass="1.225946" pos="-0.011953 0.041065 -0.038437"
                  fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <joint name="joint5"/>
                <geom name="link5_body" type="capsule" fromto="0 0 -0.255 0 0 -0.055" size="0.05"/>

                <body name="link6" quat="0.70710678 0.70710678 0 0" gravcomp="1">
                  <inertial mass="1.666555" pos="0.060149 -0.014117 -0.010517"
                    fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom name="link6_hub" class="dark" type="cylinder" fromto="0 0 -0.055 0 0 0.055" size="0.052"/>
                  <geom name="link6_body" type="capsule" fromto="0 0 0 0.088 0 0" size="0.045"/>

                  <body name="link7" pos="0.088 0 0" quat="0.70710678 0.70710678 0 0" gravcomp="1">
                    <inertial mass="0.735522" pos="0.010517 -0.004252 0.061597"
                      fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <joint name="joint7"/>
                    <geom name="link7_body" type="cylinder" fromto="0 0 -0.045 0 0 0.09" size="0.045"/>
                    <geom name="link7_flange" class="dark" type="cylinder" fromto="0 0 0.09 0 0 0.107" size="0.04"/>
                    <site name="flange" pos="0 0 0.107" size="0.01" group="4"/>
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
    <motor class="panda" name="motor1" joint="joint1"/>
    <motor class="panda" name="motor2" joint="joint2"/>
    <motor class="panda" name="motor3" joint="joint3"/>
    <motor class="panda" name="motor4" joint="joint4"/>
    <motor class="wrist" name="motor5" joint="joint5"/>
    <motor class="wrist" name="motor6" joint="joint6"/>
    <motor class="wrist" name="motor7" joint="joint7"/>
  </actuator>

  <keyframe>
    <key name="tracking_base" qpos="0.5 0.1 0 -1.501 0 1.8675 0"/>
  </keyframe>
</mujoco>
