<!-- Planar (hovering) helicopter of SPEC §2 Example 3: a rigid body free in x, y, pitch
     (theta, about world y, outer hinge) and roll (phi, about body x, inner hinge); the
     altitude is held (no z freedom), so the vertical part of the rotor thrust is reacted
     by the structure. The rotor thrust acts along the body z axis through the centre of
     mass; attitude torques act on the two hinges. -->
<mujoco model="planar_helicopter">
  <include file="common.xml"/>
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.002" gravity="0 0 -9.8"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light name="top" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="30 30 2" material="grid"/>
    <body name="carriage" pos="0 0 1.5">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
      <camera name="main" pos="-1.5 -1.5 0.9" xyaxes="0.707 -0.707 0 0.3 0.3 0.9"
              mode="trackcom"/>
      <body name="gimbal" pos="0 0 0">
        <joint name="pitch" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
        <body name="fuselage" pos="0 0 0">
          <joint name="roll" type="hinge" axis="1 0 0"/>
          <inertial pos="0 0 0" mass="2.0" diaginertia="0.04 0.05 0.08"/>
          <geom name="cabin" type="ellipsoid" size="0.28 0.14 0.14" material="blue"/>
          <geom name="tail" type="capsule" fromto="-0.25 0 0.03 -0.75 0 0.06" size="0.025"
                material="blue"/>
          <geom name="fin" type="box" pos="-0.74 0 0.12" size="0.05 0.008 0.08"
                material="accent"/>
          <geom name="mast" type="cylinder" fromto="0 0 0.1 0 0 0.22" size="0.015"
                material="dark"/>
          <geom name="rotor" type="cylinder" pos="0 0 0.23" size="0.7 0.004" rgba="0.1 0.1 0.1 0.35"/>
          <geom name="skid_l" type="capsule" fromto="0.2 0.12 -0.2 -0.2 0.12 -0.2" size="0.012"
                material="dark"/>
          <geom name="skid_r" type="capsule" fromto="0.2 -0.12 -0.2 -0.2 -0.12 -0.2"
                size="0.012" material="dark"/>
          <site name="rotor_hub" pos="0 0 0" size="0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general name="thrust" site="rotor_hub" gear="0 0 1 0 0 0" ctrllimited="true"
             ctrlrange="0 60"/>
    <motor name="pitch_torque" joint="pitch" gear="1" ctrllimited="true" ctrlrange="-5 5"/>
    <motor name="roll_torque" joint="roll" gear="1" ctrllimited="true" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
