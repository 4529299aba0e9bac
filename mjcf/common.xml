<!-- Shared visual and material defaults. Shadows and multisampling off: they dominate
     CPU (Mesa llvmpipe) render time. -->
<mujoco>
  <visual>
    <quality shadowsize="0" offsamples="0" numslices="16" numstacks="8"/>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <rgba haze="0.15 0.25 0.35 1"/>
  </visual>
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0"
             width="64" height="64"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             width="128" height="128" mark="edge" markrgb="0.3 0.4 0.5"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
    <material name="metal" rgba="0.65 0.67 0.7 1"/>
    <material name="dark" rgba="0.15 0.15 0.18 1"/>
    <material name="accent" rgba="0.9 0.45 0.1 1"/>
    <material name="blue" rgba="0.2 0.45 0.8 1"/>
    <material name="rubber" rgba="0.1 0.1 0.1 1"/>
  </asset>
</mujoco>
