HumanoidRobotCfg:
  policy_file: velocity_pvp.onnx
  joint_names: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint,
    left_ankle_roll_joint, right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint,
    right_ankle_pitch_joint, right_ankle_roll_joint, waist_yaw_joint, waist_roll_joint, waist_pitch_joint,
    head_pitch_joint, head_yaw_joint, left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint,
    left_elbow_joint, left_wrist_yaw_joint, left_wrist_pitch_joint, left_wrist_roll_joint, right_shoulder_pitch_joint,
    right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_yaw_joint, right_wrist_pitch_joint,
    right_wrist_roll_joint]
  control:
    action_scale: [0.2511, 0.2511, 0.2511, 0.2511, 0.1121, 0.1121, 0.2511, 0.2511, 0.2511, 0.2511, 0.1121,
      0.1121, 0.1121, 0.1121, 0.1121, 0.3141, 0.3141, 0.12, 0.12, 0.12, 0.12, 0.3141, 0.3141, 0.3141,
      0.12, 0.12, 0.12, 0.12, 0.3141, 0.3141, 0.3141]
    user_torque_limit: [140.0, 140.0, 140.0, 140.0, 80.0, 80.0, 140.0, 140.0, 140.0, 140.0, 80.0, 80.0,
      42.0, 80.0, 80.0, 19.0, 19.0, 42.0, 42.0, 42.0, 42.0, 19.0, 19.0, 19.0, 42.0, 42.0, 42.0, 42.0,
      19.0, 19.0, 19.0]
    kp: [139.41, 139.41, 139.41, 139.41, 93.65, 93.65, 139.41, 139.41, 139.41, 139.41, 93.65, 93.65, 93.65,
      93.65, 93.65, 15.12, 15.12, 87.51, 87.51, 87.51, 87.51, 15.12, 15.12, 15.12, 87.51, 87.51, 87.51,
      87.51, 15.12, 15.12, 15.12]
    kd: [17.75, 17.75, 17.75, 17.75, 11.92, 11.92, 17.75, 17.75, 17.75, 17.75, 11.92, 11.92, 11.92, 11.92,
      11.92, 1.93, 1.93, 11.14, 11.14, 11.14, 11.14, 1.93, 1.93, 1.93, 11.14, 11.14, 11.14, 11.14, 1.93,
      1.93, 1.93]
    default_angle: [-0.15, 0.0, -0.05, 0.3, -0.16, 0.0, -0.15, 0.0, 0.05, 0.3, -0.16, 0.0, 0.0, 0.0, 0.0,
      0.0, 0.0, 0.1, 0.1, -0.2, -0.2, 0.0, 0.0, 0.0, 0.1, -0.1, 0.2, -0.2, 0.0, 0.0, 0.0]
    decimation: 10
    max_vx: 1.0
    max_vy: 0.4
    max_vz: 1.0
  normalization:
    clip_scales: {clip_observations: 100.0, clip_actions: 100.0}
    obs_scales: {ang_vel: 0.25, lin_vel: 1.0, dof_pos: 1.0, dof_vel: 0.05, projected_gravity: 1.0, commands: 1.0}
  size: {actions_size: 31, observations_size: 102, obs_history_length: 5, gait_freq: 0.8, gait_offset: 0.5}
pvp_jax:
  env_name: LimX-Oli-31dof-Velocity
  algorithm: ppo
  srl_method: pvp
  control_dt: 0.01
  onnx: {file: velocity_pvp.onnx, input: obs, output: actions}
  observation:
    size: 515
    terms:
    - [base_ang_vel@0, 3]
    - [projected_gravity@0, 3]
    - [velocity_commands@0, 3]
    - [joint_pos@0, 31]
    - [joint_vel@0, 31]
    - [actions@0, 31]
    - [base_ang_vel@1, 3]
    - [projected_gravity@1, 3]
    - [velocity_commands@1, 3]
    - [joint_pos@1, 31]
    - [joint_vel@1, 31]
    - [actions@1, 31]
    - [base_ang_vel@2, 3]
    - [projected_gravity@2, 3]
    - [velocity_commands@2, 3]
    - [joint_pos@2, 31]
    - [joint_vel@2, 31]
    - [actions@2, 31]
    - [base_ang_vel@3, 3]
    - [projected_gravity@3, 3]
    - [velocity_commands@3, 3]
    - [joint_pos@3, 31]
    - [joint_vel@3, 31]
    - [actions@3, 31]
    - [base_ang_vel@4, 3]
    - [projected_gravity@4, 3]
    - [velocity_commands@4, 3]
    - [joint_pos@4, 31]
    - [joint_vel@4, 31]
    - [actions@4, 31]
    - [gait, 5]
    description: '515 values: 5 frames of 102, newest first (base_ang_vel 3, projected_gravity 3, velocity_commands
      3, joint_pos 31, joint_vel 31, actions 31), then gait 5'
  command_ranges:
    lin_vel_x: [-0.5, 1.0]
    lin_vel_y: [-0.4, 0.4]
    ang_vel_yaw: [-1.0, 1.0]
  gait: {base_frequency: 0.8, frequency_per_vx: 0.15, offset: 0.5, height: 0.12}
