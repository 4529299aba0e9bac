<!-- Inverted pendulum on a cart (SPEC §2 Example 1): cart 8 kg on a frictionless rail,
     pole a uniform rod of 2 kg and length 1 m (half-length 0.5 m) on a frictionless hinge.
     pole angle 0 = upright, positive towards +x; force on the cart is the input (N). -->
<mujoco model="cartpole">
  <include file="common.xml"/>
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.002" gravity="0 0 -9.8"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light name="top" pos="0 -2 4" dir="0 0.5 -1"/>
    <geom name="floor" type="plane" size="8 2 1" pos="0 0 -0.15" material="grid"/>
    <geom name="rail" type="capsule" fromto="-5 0 0 5 0 0" size="0.02" material="dark"/>
    <camera name="main" pos="0 -4.5 0.9" xyaxes="1 0 0 0 0.15 1" mode="fixed"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" limited="true" range="-5 5"
             damping="0"/>
      <inertial pos="0 0 0" mass="8" diaginertia="0.1 0.1 0.1"/>
      <geom name="cart" type="box" size="0.2 0.12 0.08" material="blue"/>
      <camera name="track" mode="trackcom" pos="0 -3.2 0.7" xyaxes="1 0 0 0 0.12 1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" damping="0"/>
        <inertial pos="0 0 0.5" mass="2" diaginertia="0.1666666667 0.1666666667 1e-6"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 1" size="0.025" material="accent"/>
        <site name="tip" pos="0 0 1" size="0.03"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="1" ctrllimited="true" ctrlrange="-1000 1000"/>
  </actuator>
</mujoco>
