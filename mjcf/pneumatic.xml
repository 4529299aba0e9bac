<!-- Pneumatic servo cylinder (SPEC §1; Richer & Hurmuzlu 2000 chamber model).
     A vertical double-acting cylinder (bore 32 mm, rod 12 mm, stroke 0.5 m) lifts a load
     on its rod. Only the mechanics live here: piston (+ rod) 0.5 kg and load 10 kg on one
     vertical slide joint "stroke" (x = 0 at mid-stroke, positive up), gravity acting,
     viscous friction beta = 100 N s/m as joint damping, end stops at x = +/-0.25 m as stiff
     joint limits. The two chamber pressures are integrated in Python by
     plants/pneumatic.py, which applies the piston force p1 A1 - p2 A2 - p_a A_r (plus the
     load-force disturbance) through qfrc_applied every physics step. Chamber 1 (cap side)
     is below the piston, chamber 2 (rod side) above it. Geometry sizes and masses below are
     overwritten from PneumaticParams by MjSpec edits; the numbers here are the defaults. -->
<mujoco model="pneumatic">
  <include file="common.xml"/>
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <asset>
    <material name="glass" rgba="0.75 0.85 0.95 0.25"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.6 -1.5 1.5" dir="-0.3 0.8 -0.6"/>
    <geom name="floor" type="plane" size="1 1 0.5" pos="0 0 -0.31" material="grid"/>
    <camera name="main" pos="0 -1.7 0.33" xyaxes="1 0 0 0 0 1" mode="fixed"/>
    <!-- stationary cylinder: transparent barrel, end caps, air ports, mounting plate -->
    <geom name="barrel" type="cylinder" pos="0 0 0" size="0.02 0.26" material="glass"/>
    <geom name="cap_bottom" type="cylinder" pos="0 0 -0.2675" size="0.026 0.0075"
          material="dark"/>
    <geom name="cap_top" type="cylinder" pos="0 0 0.2675" size="0.026 0.0075" material="dark"/>
    <geom name="port_1" type="capsule" fromto="0.026 0 -0.2675 0.06 0 -0.2675" size="0.005"
          material="dark"/>
    <geom name="port_2" type="capsule" fromto="0.026 0 0.2675 0.06 0 0.2675" size="0.005"
          material="dark"/>
    <geom name="mount" type="box" pos="0 0 -0.2875" size="0.07 0.07 0.0125" material="metal"/>
    <!-- moving part: piston + rod, with the load block fixed on top of the rod -->
    <body name="piston" pos="0 0 0">
      <joint name="stroke" type="slide" axis="0 0 1" limited="true" range="-0.25 0.25"
             damping="100" solreflimit="0.004 1"/>
      <inertial pos="0 0 0.2" mass="0.5" diaginertia="0.006 0.006 0.0001"/>
      <geom name="piston" type="cylinder" pos="0 0 0" size="0.0158 0.01" material="accent"/>
      <geom name="rod" type="cylinder" fromto="0 0 0.01 0 0 0.62" size="0.006"
            material="metal"/>
      <body name="load" pos="0 0 0.67">
        <inertial pos="0 0 0" mass="10" diaginertia="0.0297 0.0297 0.0427"/>
        <geom name="load" type="box" size="0.08 0.08 0.05" material="blue"/>
        <site name="load" pos="0 0 0" size="0.01"/>
      </body>
    </body>
  </worldbody>
</mujoco>
