<mujoco model="pendulum">
  <!-- A rod on a motorised hinge, angle from upright (the plugin example's MuJoCo plant) -->
  <compiler angle="radian"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual><quality shadowsize="0" offsamples="0"/></visual>
  <worldbody>
    <light pos="0 -2 3" dir="0 1 -1"/>
    <geom name="floor" type="plane" size="2 2 0.5" pos="0 0 -0.6" rgba="0.8 0.8 0.8 1"/>
    <camera name="main" pos="0 -2.5 0.3" xyaxes="1 0 0 0 0 1"/>
    <body name="rod">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 0.5" size="0.02" rgba="0.2 0.4 0.8 1"/>
      <inertial pos="0 0 0.25" mass="1" diaginertia="0.0208333 0.0208333 1e-6"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" ctrlrange="-5 5" ctrllimited="true"/>
  </actuator>
</mujoco>
