<mujoco model="oli scene">
  <!-- LimX Oli on a flat floor. Contacts are explicit pairs only (every geom has
       contype = conaffinity = 0), so MJX checks 2 sole boxes against the floor plus the
       robot's 5 leg self-collision pairs and nothing else. -->
  <include file="oli.xml"/>

  <statistic center="0 0 0.8" extent="1.8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-15" offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="0.1 0.15 0.2"
             width="512" height="3072"/>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.25 0.3 0.35"
             rgb2="0.15 0.2 0.25" mark="edge" markrgb="0.7 0.7 0.7" width="300" height="300"/>
    <material name="floor" texture="checker" texuniform="true" texrepeat="4 4"
              reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="0"
          conaffinity="0"/>
    <camera name="front" mode="trackcom" pos="2.2 -1.2 1.1" xyaxes="0.479 0.878 0 -0.121 0.066 0.99"/>
  </worldbody>

  <contact>
    <!-- Sole boxes (URDF collision boxes) on the floor: condim 3, friction 1.0. -->
    <pair name="left_foot__floor" geom1="left_foot" geom2="floor" condim="3"
          friction="1 1 0.005 0.0001 0.0001"/>
    <pair name="right_foot__floor" geom1="right_foot" geom2="floor" condim="3"
          friction="1 1 0.005 0.0001 0.0001"/>
  </contact>

  <sensor>
    <!-- Number of sole-floor contacts (0..4 for a box on a plane); > 0 means the foot is
         down. Geom-geom contact sensors are the kind MJX's JAX backend computes. -->
    <contact name="left_foot_contact" geom1="left_foot" geom2="floor" data="found"/>
    <contact name="right_foot_contact" geom1="right_foot" geom2="floor" data="found"/>
  </sensor>
</mujoco>
