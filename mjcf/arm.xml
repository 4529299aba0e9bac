<!-- Two-link knee-rehabilitation arm in the vertical x-z plane (SPEC §5).
     q = 0: both links horizontal along +x; positive angles lift towards +z.
     Parameters are ASSUMED (Table I of the study is missing from our copy): m1 = 2.00 kg,
     m2 = 0.85 kg, l1 = 0.35 m, l2 = 0.31 m, lc_i = l_i / 2, I1 = 61.25e-3, I2 = 20.42e-3 kg m^2
     (about the centre of mass, around the hinge axis), g = 9.81 m/s^2. -->
<mujoco model="rehab_arm">
  <include file="common.xml"/>
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0"/>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0"/>
  </default>
  <worldbody>
    <light name="top" pos="0.2 -1.5 2.5" dir="0 0.5 -1"/>
    <geom name="floor" type="plane" size="2 2 1" pos="0 0 -0.8" material="grid"/>
    <geom name="mount" type="box" pos="0 0.06 -0.4" size="0.04 0.02 0.4" material="dark"/>
    <camera name="main" pos="0.1 -2.0 0.1" xyaxes="1 0 0 0 0 1" mode="fixed"/>
    <body name="link1" pos="0 0 0">
      <joint name="joint1"/>
      <inertial pos="0.175 0 0" mass="2.0" diaginertia="1e-4 0.06125 0.06125"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0.35 0 0" size="0.03" material="blue"/>
      <body name="link2" pos="0.35 0 0">
        <joint name="joint2"/>
        <inertial pos="0.155 0 0" mass="0.85" diaginertia="1e-4 0.02042 0.02042"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0.31 0 0" size="0.025"
              material="accent"/>
        <site name="end_effector" pos="0.31 0 0" size="0.03" rgba="0.9 0.9 0.2 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau1" joint="joint1" gear="1" ctrllimited="true" ctrlrange="-150 150"/>
    <motor name="tau2" joint="joint2" gear="1" ctrllimited="true" ctrlrange="-150 150"/>
  </actuator>
</mujoco>
