<!-- Omnidirectional robot with three omni-wheels at 120 deg (SPEC §2 Example 2).

     Generated layout, SI units, angles in radians. The base (chassis, 10.2 kg, yaw inertia
     0.32 kg m^2, a 0.5 m disk) moves on slide x, slide y, slide z (it rests on its wheels
     under gravity) and a yaw hinge: no free joint, no quaternions in qpos.
     Wheel i (i = 1, 2, 3) drives along the body direction alpha_i = 120, 0, -120 deg and sits
     at body angle alpha_i + 90 deg, distance L = 0.2 m from the yaw axis; its hinge axis points
     radially outwards, so a positive wheel speed rolls the base along +alpha_i and a positive
     torque on every wheel turns the robot clockwise (negative yaw acceleration).
     Each wheel carries 12 passive ellipsoid rollers (semi-axes 0.0252 along the roller axis,
     0.012 across) on frictionless hinges tangent to the rim, centred 0.038 m from the axle: the
     outer envelope is a circle of radius r = 0.038 + 0.012 = 0.05 m to within 0.05 %
     (a^2 ~ b (b + R_c) matches the roller profile's curvature to the rim's). Rollers touch
     only the floor (contype/conaffinity), which has contact priority: its friction, condim 3
     and solref set the wheel-floor contact (traction along the drive direction, free rolling
     across it through the rollers). -->
<mujoco model="omni">
  <include file="common.xml"/>
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81" cone="pyramidal"
          noslip_iterations="3"/>
  <asset>
    <material name="omni_floor" texture="grid" texrepeat="15 15" reflectance="0"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="wheel">
      <joint type="hinge" axis="1 0 0" damping="0.005"/>
    </default>
    <default class="hub">
      <geom type="cylinder" fromto="-0.008 0 0 0.008 0 0" size="0.03" material="metal"/>
    </default>
    <default class="roller">
      <joint type="hinge" axis="1 0 0" damping="0"/>
      <geom type="ellipsoid" size="0.0252 0.012 0.012" contype="1" conaffinity="0" material="rubber"/>
    </default>
  </default>
  <worldbody>
    <light name="top" pos="0 0 12" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="15 15 1" material="omni_floor" contype="0"
          conaffinity="1" priority="1" condim="3" friction="1 0.005 0.0001" solref="0.004 1"/>
    <camera name="overview" pos="0 -13 17" xyaxes="1 0 0 0 0.8 0.6" fovy="70"/>
    <body name="base" pos="0 0 0.05">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0.09" mass="10.2" diaginertia="0.17 0.17 0.32"/>
      <geom name="chassis" type="cylinder" pos="0 0 0.09" size="0.25 0.03" material="blue"/>
      <geom name="heading" type="box" pos="0.16 0 0.125" size="0.07 0.02 0.006"
            material="accent"/>
      <site name="center" pos="0 0 0.09" size="0.02"/>
      <camera name="main" mode="trackcom" pos="0 -1.5 1.4" xyaxes="1 0 0 0 0.68 0.73"/>
      <!-- wheel 1: drives along body angle 120 deg, sits at 210 deg -->
      <body name="wheel1" pos="-0.173205 -0.1 0" xyaxes="-0.866025 -0.5 0 0.5 -0.866025 0">
        <joint name="wheel1" class="wheel"/>
        <inertial pos="0 0 0" mass="0.25" diaginertia="1.125e-4 6.5e-5 6.5e-5"/>
        <geom class="hub"/>
        <body name="roller1_0" pos="0 0 -0.038" xyaxes="0 1 0 0 0 -1">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_1" pos="0 0.019 -0.032909" xyaxes="0 0.866025 0.5 0 0.5 -0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_2" pos="0 0.032909 -0.019" xyaxes="0 0.5 0.866025 0 0.866025 -0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_3" pos="0 0.038 -2.32683e-18" xyaxes="0 6.12323e-17 1 0 1 -6.12323e-17">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_4" pos="0 0.032909 0.019" xyaxes="0 -0.5 0.866025 0 0.866025 0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_5" pos="0 0.019 0.032909" xyaxes="0 -0.866025 0.5 0 0.5 0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_6" pos="0 4.65366e-18 0.038" xyaxes="0 -1 1.22465e-16 0 1.22465e-16 1">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_7" pos="0 -0.019 0.032909" xyaxes="0 -0.866025 -0.5 0 -0.5 0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_8" pos="0 -0.032909 0.019" xyaxes="0 -0.5 -0.866025 0 -0.866025 0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_9" pos="0 -0.038 6.98049e-18" xyaxes="0 -1.83697e-16 -1 0 -1 1.83697e-16">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_10" pos="0 -0.032909 -0.019" xyaxes="0 0.5 -0.866025 0 -0.866025 -0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller1_11" pos="0 -0.019 -0.032909" xyaxes="0 0.866025 -0.5 0 -0.5 -0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
      </body>
      <!-- wheel 2: drives along body angle 0 deg, sits at 90 deg -->
      <body name="wheel2" pos="0 0.2 0" xyaxes="0 1 0 -1 0 0">
        <joint name="wheel2" class="wheel"/>
        <inertial pos="0 0 0" mass="0.25" diaginertia="1.125e-4 6.5e-5 6.5e-5"/>
        <geom class="hub"/>
        <body name="roller2_0" pos="0 0 -0.038" xyaxes="0 1 0 0 0 -1">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_1" pos="0 0.019 -0.032909" xyaxes="0 0.866025 0.5 0 0.5 -0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_2" pos="0 0.032909 -0.019" xyaxes="0 0.5 0.866025 0 0.866025 -0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_3" pos="0 0.038 -2.32683e-18" xyaxes="0 6.12323e-17 1 0 1 -6.12323e-17">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_4" pos="0 0.032909 0.019" xyaxes="0 -0.5 0.866025 0 0.866025 0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_5" pos="0 0.019 0.032909" xyaxes="0 -0.866025 0.5 0 0.5 0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_6" pos="0 4.65366e-18 0.038" xyaxes="0 -1 1.22465e-16 0 1.22465e-16 1">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_7" pos="0 -0.019 0.032909" xyaxes="0 -0.866025 -0.5 0 -0.5 0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_8" pos="0 -0.032909 0.019" xyaxes="0 -0.5 -0.866025 0 -0.866025 0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_9" pos="0 -0.038 6.98049e-18" xyaxes="0 -1.83697e-16 -1 0 -1 1.83697e-16">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_10" pos="0 -0.032909 -0.019" xyaxes="0 0.5 -0.866025 0 -0.866025 -0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller2_11" pos="0 -0.019 -0.032909" xyaxes="0 0.866025 -0.5 0 -0.5 -0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
      </body>
      <!-- wheel 3: drives along body angle -120 deg, sits at -30 deg -->
      <body name="wheel3" pos="0.173205 -0.1 0" xyaxes="0.866025 -0.5 0 0.5 0.866025 0">
        <joint name="wheel3" class="wheel"/>
        <inertial pos="0 0 0" mass="0.25" diaginertia="1.125e-4 6.5e-5 6.5e-5"/>
        <geom class="hub"/>
        <body name="roller3_0" pos="0 0 -0.038" xyaxes="0 1 0 0 0 -1">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_1" pos="0 0.019 -0.032909" xyaxes="0 0.866025 0.5 0 0.5 -0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_2" pos="0 0.032909 -0.019" xyaxes="0 0.5 0.866025 0 0.866025 -0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_3" pos="0 0.038 -2.32683e-18" xyaxes="0 6.12323e-17 1 0 1 -6.12323e-17">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_4" pos="0 0.032909 0.019" xyaxes="0 -0.5 0.866025 0 0.866025 0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_5" pos="0 0.019 0.032909" xyaxes="0 -0.866025 0.5 0 0.5 0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_6" pos="0 4.65366e-18 0.038" xyaxes="0 -1 1.22465e-16 0 1.22465e-16 1">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_7" pos="0 -0.019 0.032909" xyaxes="0 -0.866025 -0.5 0 -0.5 0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_8" pos="0 -0.032909 0.019" xyaxes="0 -0.5 -0.866025 0 -0.866025 0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_9" pos="0 -0.038 6.98049e-18" xyaxes="0 -1.83697e-16 -1 0 -1 1.83697e-16">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_10" pos="0 -0.032909 -0.019" xyaxes="0 0.5 -0.866025 0 -0.866025 -0.5">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
        <body name="roller3_11" pos="0 -0.019 -0.032909" xyaxes="0 0.866025 -0.5 0 -0.5 -0.866025">
          <joint class="roller"/><geom class="roller"/>
          <inertial pos="0 0 0" mass="0.008" diaginertia="4.608e-07 1.246e-06 1.246e-06"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="wheel1" joint="wheel1" gear="1" ctrllimited="true" ctrlrange="-20 20"/>
    <motor name="wheel2" joint="wheel2" gear="1" ctrllimited="true" ctrlrange="-20 20"/>
    <motor name="wheel3" joint="wheel3" gear="1" ctrllimited="true" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
