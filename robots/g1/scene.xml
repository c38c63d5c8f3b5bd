<mujoco model="g1_29dof scene">
  <!-- Written by scripts/build_g1_mjcf.py: G1 on a flat floor. -->
  <include file="g1.xml" />
  <statistic center="0 0 0.6" extent="1.6" />
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0" />
    <global azimuth="150" elevation="-20" offwidth="1280" offheight="960" />
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="0.1 0.15 0.2" width="512" height="3072" />
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.15 0.2 0.25" mark="edge" markrgb="0.7 0.7 0.7" width="300" height="300" />
    <material name="grid" texture="grid" texrepeat="4 4" texuniform="true" reflectance="0.1" />
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="true" />
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="0" />
  </worldbody>
  <contact>
    <pair geom1="left_foot_heel_outer" geom2="floor" condim="3" />
    <pair geom1="left_foot_heel_inner" geom2="floor" condim="3" />
    <pair geom1="left_foot_toe_outer" geom2="floor" condim="3" />
    <pair geom1="left_foot_toe_inner" geom2="floor" condim="3" />
    <pair geom1="right_foot_heel_inner" geom2="floor" condim="3" />
    <pair geom1="right_foot_heel_outer" geom2="floor" condim="3" />
    <pair geom1="right_foot_toe_inner" geom2="floor" condim="3" />
    <pair geom1="right_foot_toe_outer" geom2="floor" condim="3" />
  </contact>
</mujoco>
