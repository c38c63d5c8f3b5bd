<mujoco model="g1_29dof">
  <!-- Unitree G1 29-DoF for MJX, written by scripts/build_g1_mjcf.py from the numbers of Unitree's g1_29dof.xml. PD gains, stand pose and action scale: unitree_rl_lab UNITREE_G1_29DOF_CFG (see robots/g1/constants.py). Do not edit by hand. -->
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.002" integrator="Euler" iterations="5" ls_iterations="8">
    <flag eulerdamp="disable" />
  </option>
  <default>
    <default class="g1">
      <joint damping="0.05" armature="0.01" />
      <geom contype="0" conaffinity="0" density="0" group="3" rgba="0.2 0.2 0.22 0.4" />
      <default class="visual_light">
        <geom group="2" rgba="0.7 0.7 0.72 1" />
      </default>
      <default class="visual_dark">
        <geom group="2" rgba="0.2 0.2 0.22 1" />
      </default>
      <site group="5" rgba="1 0 0 0.3" />
      <position inheritrange="1" forcelimited="true" />
      <default class="hip_pitch">
        <position kp="100" kv="2" forcerange="-88 88" />
      </default>
      <default class="hip_roll">
        <position kp="100" kv="2" forcerange="-88 88" />
      </default>
      <default class="hip_yaw">
        <position kp="100" kv="2" forcerange="-88 88" />
      </default>
      <default class="knee">
        <position kp="150" kv="4" forcerange="-139 139" />
      </default>
      <default class="ankle_pitch">
        <position kp="40" kv="2" forcerange="-50 50" />
      </default>
      <default class="ankle_roll">
        <position kp="40" kv="2" forcerange="-50 50" />
      </default>
      <default class="waist_yaw">
        <position kp="200" kv="5" forcerange="-88 88" />
      </default>
      <default class="waist_roll">
        <position kp="40" kv="5" forcerange="-50 50" />
      </default>
      <default class="waist_pitch">
        <position kp="40" kv="5" forcerange="-50 50" />
      </default>
      <default class="shoulder_pitch">
        <position kp="40" kv="1" forcerange="-25 25" />
      </default>
      <default class="shoulder_roll">
        <position kp="40" kv="1" forcerange="-25 25" />
      </default>
      <default class="shoulder_yaw">
        <position kp="40" kv="1" forcerange="-25 25" />
      </default>
      <default class="elbow">
        <position kp="40" kv="1" forcerange="-25 25" />
      </default>
      <default class="wrist_roll">
        <position kp="40" kv="1" forcerange="-25 25" />
      </default>
      <default class="wrist_pitch">
        <position kp="40" kv="1" forcerange="-5 5" />
      </default>
      <default class="wrist_yaw">
        <position kp="40" kv="1" forcerange="-5 5" />
      </default>
      <default class="foot_contact">
        <geom type="sphere" group="3" condim="3" rgba="0.8 0.2 0.2 1" />
      </default>
    </default>
  </default>
  <worldbody>
    <body name="pelvis" pos="0 0 0.793" childclass="g1">
      <inertial pos="0 0 -0.07605" quat="1 0 -0.000399148 0" mass="3.813" diaginertia="0.010549 0.0093089 0.0079184" />
      <freejoint name="floating_base_joint" />
      <site name="imu" pos="0.04525 0 -0.08339" size="0.01" />
      <geom class="visual_light" type="box" pos="0.0015 0 -0.09" size="0.06 0.068 0.062" />
      <geom class="visual_dark" type="box" pos="0 0 -0.02" size="0.045 0.055 0.025" />
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027">
        <inertial pos="0.002741 0.047791 -0.02606" quat="0.954862 0.293964 0.0302556 0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212" />
        <joint name="left_hip_pitch_joint" class="hip_pitch" axis="0 1 0" range="-2.5307 2.8798" />
        <geom class="visual_dark" type="capsule" fromto="0 0 0 0 0.052 -0.030465" size="0.042" />
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 -0.001045 -0.087934" quat="0.977808 -1.97119e-05 0.205576 -0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755" />
          <joint name="left_hip_roll_joint" class="hip_roll" axis="1 0 0" range="-0.5236 2.9671" />
          <geom class="visual_light" type="capsule" fromto="0 0 0 0.025001 0 -0.12412" size="0.045" />
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 -0.010981 -0.15078" quat="0.600598 0.15832 0.223482 0.751181" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139" />
            <joint name="left_hip_yaw_joint" class="hip_yaw" axis="0 0 1" range="-2.7576 2.7576" />
            <geom name="left_thigh" type="capsule" fromto="0 0 -0.04 -0.07 0 -0.15" size="0.05" />
            <geom class="visual_light" type="capsule" fromto="0 0 0 -0.078273 0.0021489 -0.17734" size="0.068" />
            <body name="left_knee_link" pos="-0.078273 0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 0.003964 -0.12074" quat="0.923418 -0.0327699 0.0158246 0.382067" mass="1.932" diaginertia="0.0113804 0.0112778 0.00146458" />
              <joint name="left_knee_joint" class="knee" axis="0 1 0" range="-0.087267 2.8798" />
              <geom name="left_shin" type="capsule" fromto="0.01 0 -0.06 0 0 -0.25" size="0.04" />
              <geom class="visual_light" type="capsule" fromto="0 0 0 0 -9.4445e-05 -0.30001" size="0.05" />
              <body name="left_ankle_pitch_link" pos="0 -9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06" />
                <joint name="left_ankle_pitch_joint" class="ankle_pitch" axis="0 1 0" range="-0.87267 0.5236" />
                <geom class="visual_dark" type="sphere" pos="0 0 0" size="0.025" />
                <body name="left_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="-0.000481092 0.728482 -0.000618967 0.685065" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621" />
                  <joint name="left_ankle_roll_joint" class="ankle_roll" axis="1 0 0" range="-0.2618 0.2618" />
                  <geom name="left_foot_heel_outer" class="foot_contact" pos="-0.05 0.025 -0.03" size="0.005" />
                  <geom name="left_foot_heel_inner" class="foot_contact" pos="-0.05 -0.025 -0.03" size="0.005" />
                  <geom name="left_foot_toe_outer" class="foot_contact" pos="0.12 0.03 -0.03" size="0.005" />
                  <geom name="left_foot_toe_inner" class="foot_contact" pos="0.12 -0.03 -0.03" size="0.005" />
                  <site name="left_foot_sole" type="box" pos="0.035 0 -0.03" size="0.1 0.045 0.015" />
                  <geom name="left_foot" type="capsule" fromto="-0.035 0 -0.01 0.11 0 -0.01" size="0.025" />
                  <geom class="visual_dark" type="box" pos="0.038 0 -0.0085" size="0.104 0.038 0.0255" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027">
        <inertial pos="0.002741 -0.047791 -0.02606" quat="0.954862 -0.293964 0.0302556 -0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212" />
        <joint name="right_hip_pitch_joint" class="hip_pitch" axis="0 1 0" range="-2.5307 2.8798" />
        <geom class="visual_dark" type="capsule" fromto="0 0 0 0 -0.052 -0.030465" size="0.042" />
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 0.001045 -0.087934" quat="0.977808 1.97119e-05 0.205576 0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755" />
          <joint name="right_hip_roll_joint" class="hip_roll" axis="1 0 0" range="-2.9671 0.5236" />
          <geom class="visual_light" type="capsule" fromto="0 0 0 0.025001 0 -0.12412" size="0.045" />
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 0.010981 -0.15078" quat="0.751181 0.223482 0.15832 0.600598" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139" />
            <joint name="right_hip_yaw_joint" class="hip_yaw" axis="0 0 1" range="-2.7576 2.7576" />
            <geom name="right_thigh" type="capsule" fromto="0 0 -0.04 -0.07 0 -0.15" size="0.05" />
            <geom class="visual_light" type="capsule" fromto="0 0 0 -0.078273 -0.0021489 -0.17734" size="0.068" />
            <body name="right_knee_link" pos="-0.078273 -0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 -0.003964 -0.12074" quat="0.923439 0.0345276 0.0116333 -0.382012" mass="1.932" diaginertia="0.011374 0.0112843 0.00146452" />
              <joint name="right_knee_joint" class="knee" axis="0 1 0" range="-0.087267 2.8798" />
              <geom name="right_shin" type="capsule" fromto="0.01 0 -0.06 0 0 -0.25" size="0.04" />
              <geom class="visual_light" type="capsule" fromto="0 0 0 0 9.4445e-05 -0.30001" size="0.05" />
              <body name="right_ankle_pitch_link" pos="0 9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06" />
                <joint name="right_ankle_pitch_joint" class="ankle_pitch" axis="0 1 0" range="-0.87267 0.5236" />
                <geom class="visual_dark" type="sphere" pos="0 0 0" size="0.025" />
                <body name="right_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="0.000481092 0.728482 0.000618967 0.685065" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621" />
                  <joint name="right_ankle_roll_joint" class="ankle_roll" axis="1 0 0" range="-0.2618 0.2618" />
                  <geom name="right_foot_heel_inner" class="foot_contact" pos="-0.05 0.025 -0.03" size="0.005" />
                  <geom name="right_foot_heel_outer" class="foot_contact" pos="-0.05 -0.025 -0.03" size="0.005" />
                  <geom name="right_foot_toe_inner" class="foot_contact" pos="0.12 0.03 -0.03" size="0.005" />
                  <geom name="right_foot_toe_outer" class="foot_contact" pos="0.12 -0.03 -0.03" size="0.005" />
                  <site name="right_foot_sole" type="box" pos="0.035 0 -0.03" size="0.1 0.045 0.015" />
                  <geom name="right_foot" type="capsule" fromto="-0.035 0 -0.01 0.11 0 -0.01" size="0.025" />
                  <geom class="visual_dark" type="box" pos="0.038 0 -0.0085" size="0.104 0.038 0.0255" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist_yaw_link" pos="0 0 0">
        <inertial pos="0.003964 0 0.018769" quat="-0.0178291 0.628464 0.0282471 0.777121" mass="0.244" diaginertia="0.000158561 0.000124229 9.67669e-05" />
        <joint name="waist_yaw_joint" class="waist_yaw" axis="0 0 1" range="-2.618 2.618" />
        <geom class="visual_dark" type="capsule" fromto="0 0 0 -0.0039635 0 0.035" size="0.04" />
        <body name="waist_roll_link" pos="-0.0039635 0 0.035">
          <inertial pos="0 -0.000236 0.010111" quat="0.99979 0.020492 0 0" mass="0.047" diaginertia="7.515e-06 6.40206e-06 3.98394e-06" />
          <joint name="waist_roll_joint" class="waist_roll" axis="1 0 0" range="-0.52 0.52" />
          <geom class="visual_dark" type="sphere" pos="0 0 0.01" size="0.028" />
          <body name="torso_link" pos="0 0 0.019">
            <inertial pos="0.00331658 0.000261533 0.179856" quat="0.999831 0.000376204 0.0179895 -0.00377704" mass="9.598" diaginertia="0.12407 0.111951 0.0325382" />
            <joint name="waist_pitch_joint" class="waist_pitch" axis="0 1 0" range="-0.52 0.52" />
            <geom class="visual_light" type="box" pos="0.0085 0 0.15" size="0.068 0.09 0.13" />
            <geom class="visual_dark" type="box" pos="0.006 0 0.2175" size="0.072 0.075 0.0145" />
            <geom class="visual_dark" type="box" pos="0.0045 0 -0.022" size="0.058 0.067 0.02" />
            <geom class="visual_dark" type="capsule" fromto="0.005 0 0.27 0.005 0 0.31" size="0.03" />
            <geom class="visual_light" type="ellipsoid" pos="0.008 0 0.385" size="0.07 0.075 0.09" />
            <geom class="visual_dark" type="ellipsoid" pos="0.04 0 0.39" size="0.042 0.06 0.05" />
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.23778" quat="0.990264 0.139201 1.38722e-05 -9.86868e-05">
              <inertial pos="0 0.035892 -0.011628" quat="0.654152 0.0130458 -0.326267 0.68225" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394" />
              <joint name="left_shoulder_pitch_joint" class="shoulder_pitch" axis="0 1 0" range="-3.0892 2.6704" />
              <geom class="visual_dark" type="capsule" fromto="0 0 0 0 0.038 -0.013831" size="0.039" />
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.990268 -0.139172 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243" quat="0.701256 -0.0196223 -0.00710317 0.712604" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977" />
                <joint name="left_shoulder_roll_joint" class="shoulder_roll" axis="1 0 0" range="-1.5882 2.2515" />
                <geom class="visual_light" type="capsule" fromto="0 0 0 0 0.00624 -0.1032" size="0.035" />
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial pos="0.010773 -0.002949 -0.072009" quat="0.716879 -0.0964829 -0.0679942 0.687134" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661" />
                  <joint name="left_shoulder_yaw_joint" class="shoulder_yaw" axis="0 0 1" range="-2.618 2.618" />
                  <geom class="visual_light" type="capsule" fromto="0 0 0 0.015783 0 -0.080518" size="0.033" />
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 0.004454 -0.010062" quat="0.541765 0.636132 0.388821 0.388129" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353" />
                    <joint name="left_elbow_joint" class="elbow" axis="0 1 0" range="-1.0472 2.0944" />
                    <geom class="visual_dark" type="sphere" pos="0 0 0" size="0.034" />
                    <geom class="visual_light" type="capsule" fromto="0 0 0 0.1 0.00188791 -0.01" size="0.03" />
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial pos="0.0171394 0.000537591 4.8864e-07" quat="0.575338 0.411667 -0.574906 0.411094" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05" />
                      <joint name="left_wrist_roll_joint" class="wrist_roll" axis="1 0 0" range="-1.97222 1.97222" />
                      <geom class="visual_light" type="capsule" fromto="0 0 0 0.038 0 0" size="0.028" />
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 -0.00111685 -0.00111658" quat="0.249998 0.661363 0.293036 0.643608" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648" />
                        <joint name="left_wrist_pitch_joint" class="wrist_pitch" axis="0 1 0" range="-1.61443 1.61443" />
                        <geom class="visual_dark" type="capsule" fromto="0 0 0 0.046 0 0" size="0.028" />
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 0.000191745 0.00161742" quat="0.510571 0.526295 0.468078 0.493188" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566" />
                          <joint name="left_wrist_yaw_joint" class="wrist_yaw" axis="0 0 1" range="-1.61443 1.61443" />
                          <geom name="left_hand" type="capsule" fromto="0.075 -0.0115 0.01 0.14 -0.0115 0.01" size="0.035" />
                          <geom class="visual_light" type="capsule" fromto="0 0 0 0.04 0 0" size="0.028" />
                          <geom class="visual_dark" type="box" pos="0.1 -0.0115 0.01" size="0.06 0.036 0.045" />
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.23778" quat="0.990264 -0.139201 1.38722e-05 9.86868e-05">
              <inertial pos="0 -0.035892 -0.011628" quat="0.68225 -0.326267 0.0130458 0.654152" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394" />
              <joint name="right_shoulder_pitch_joint" class="shoulder_pitch" axis="0 1 0" range="-3.0892 2.6704" />
              <geom class="visual_dark" type="capsule" fromto="0 0 0 0 -0.038 -0.013831" size="0.039" />
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.990268 0.139172 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243" quat="0.712604 -0.00710317 -0.0196223 0.701256" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977" />
                <joint name="right_shoulder_roll_joint" class="shoulder_roll" axis="1 0 0" range="-2.2515 1.5882" />
                <geom class="visual_light" type="capsule" fromto="0 0 0 0 -0.00624 -0.1032" size="0.035" />
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial pos="0.010773 0.002949 -0.072009" quat="0.687134 -0.0679942 -0.0964829 0.716879" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661" />
                  <joint name="right_shoulder_yaw_joint" class="shoulder_yaw" axis="0 0 1" range="-2.618 2.618" />
                  <geom class="visual_light" type="capsule" fromto="0 0 0 0.015783 0 -0.080518" size="0.033" />
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 -0.004454 -0.010062" quat="0.388129 0.388821 0.636132 0.541765" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353" />
                    <joint name="right_elbow_joint" class="elbow" axis="0 1 0" range="-1.0472 2.0944" />
                    <geom class="visual_dark" type="sphere" pos="0 0 0" size="0.034" />
                    <geom class="visual_light" type="capsule" fromto="0 0 0 0.1 -0.00188791 -0.01" size="0.03" />
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial pos="0.0171394 -0.000537591 4.8864e-07" quat="0.411667 0.575338 -0.411094 0.574906" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05" />
                      <joint name="right_wrist_roll_joint" class="wrist_roll" axis="1 0 0" range="-1.97222 1.97222" />
                      <geom class="visual_light" type="capsule" fromto="0 0 0 0.038 0 0" size="0.028" />
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 0.00111685 -0.00111658" quat="0.643608 0.293036 0.661363 0.249998" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648" />
                        <joint name="right_wrist_pitch_joint" class="wrist_pitch" axis="0 1 0" range="-1.61443 1.61443" />
                        <geom class="visual_dark" type="capsule" fromto="0 0 0 0.046 0 0" size="0.028" />
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 -0.000191745 0.00161742" quat="0.493188 0.468078 0.526295 0.510571" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566" />
                          <joint name="right_wrist_yaw_joint" class="wrist_yaw" axis="0 0 1" range="-1.61443 1.61443" />
                          <geom name="right_hand" type="capsule" fromto="0.075 0.0115 0.01 0.14 0.0115 0.01" size="0.035" />
                          <geom class="visual_light" type="capsule" fromto="0 0 0 0.04 0 0" size="0.028" />
                          <geom class="visual_dark" type="box" pos="0.1 0.0115 0.01" size="0.06 0.036 0.045" />
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="left_foot" geom2="right_foot" condim="1" />
    <pair geom1="left_shin" geom2="right_shin" condim="1" />
    <pair geom1="left_foot" geom2="right_shin" condim="1" />
    <pair geom1="right_foot" geom2="left_shin" condim="1" />
    <pair geom1="left_thigh" geom2="right_thigh" condim="1" />
    <pair geom1="left_hand" geom2="left_thigh" condim="1" />
    <pair geom1="right_hand" geom2="right_thigh" condim="1" />
  </contact>
  <actuator>
    <position name="left_hip_pitch" joint="left_hip_pitch_joint" class="hip_pitch" />
    <position name="left_hip_roll" joint="left_hip_roll_joint" class="hip_roll" />
    <position name="left_hip_yaw" joint="left_hip_yaw_joint" class="hip_yaw" />
    <position name="left_knee" joint="left_knee_joint" class="knee" />
    <position name="left_ankle_pitch" joint="left_ankle_pitch_joint" class="ankle_pitch" />
    <position name="left_ankle_roll" joint="left_ankle_roll_joint" class="ankle_roll" />
    <position name="right_hip_pitch" joint="right_hip_pitch_joint" class="hip_pitch" />
    <position name="right_hip_roll" joint="right_hip_roll_joint" class="hip_roll" />
    <position name="right_hip_yaw" joint="right_hip_yaw_joint" class="hip_yaw" />
    <position name="right_knee" joint="right_knee_joint" class="knee" />
    <position name="right_ankle_pitch" joint="right_ankle_pitch_joint" class="ankle_pitch" />
    <position name="right_ankle_roll" joint="right_ankle_roll_joint" class="ankle_roll" />
    <position name="waist_yaw" joint="waist_yaw_joint" class="waist_yaw" />
    <position name="waist_roll" joint="waist_roll_joint" class="waist_roll" />
    <position name="waist_pitch" joint="waist_pitch_joint" class="waist_pitch" />
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch_joint" class="shoulder_pitch" />
    <position name="left_shoulder_roll" joint="left_shoulder_roll_joint" class="shoulder_roll" />
    <position name="left_shoulder_yaw" joint="left_shoulder_yaw_joint" class="shoulder_yaw" />
    <position name="left_elbow" joint="left_elbow_joint" class="elbow" />
    <position name="left_wrist_roll" joint="left_wrist_roll_joint" class="wrist_roll" />
    <position name="left_wrist_pitch" joint="left_wrist_pitch_joint" class="wrist_pitch" />
    <position name="left_wrist_yaw" joint="left_wrist_yaw_joint" class="wrist_yaw" />
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch_joint" class="shoulder_pitch" />
    <position name="right_shoulder_roll" joint="right_shoulder_roll_joint" class="shoulder_roll" />
    <position name="right_shoulder_yaw" joint="right_shoulder_yaw_joint" class="shoulder_yaw" />
    <position name="right_elbow" joint="right_elbow_joint" class="elbow" />
    <position name="right_wrist_roll" joint="right_wrist_roll_joint" class="wrist_roll" />
    <position name="right_wrist_pitch" joint="right_wrist_pitch_joint" class="wrist_pitch" />
    <position name="right_wrist_yaw" joint="right_wrist_yaw_joint" class="wrist_yaw" />
  </actuator>
  <sensor>
    <gyro name="imu_gyro" site="imu" />
    <accelerometer name="imu_acc" site="imu" />
    <framequat name="imu_quat" objtype="site" objname="imu" />
    <velocimeter name="imu_linvel" site="imu" />
    <touch name="left_foot_touch" site="left_foot_sole" />
    <touch name="right_foot_touch" site="right_foot_sole" />
  </sensor>
  <keyframe>
    <key name="stand" qpos="0 0 0.784202 1 0 0 0 -0.1 0 0 0.3 -0.2 0 -0.1 0 0 0.3 -0.2 0 0 0 0 0.3 0.25 0 0.97 0.15 0 0 0.3 -0.25 0 0.97 -0.15 0 0" ctrl="-0.1 0 0 0.3 -0.2 0 -0.1 0 0 0.3 -0.2 0 0 0 0 0.3 0.25 0 0.97 0.15 0 0 0.3 -0.25 0 0.97 -0.15 0 0" />
  </keyframe>
</mujoco>
