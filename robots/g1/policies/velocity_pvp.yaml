HumanoidRobotCfg:
  policy_file: velocity_pvp.onnx
  joint_names: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint, left_ankle_pitch_joint,
    left_ankle_roll_joint, right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint,
    right_ankle_pitch_joint, right_ankle_roll_joint, waist_yaw_joint, waist_roll_joint, waist_pitch_joint,
    left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint,
    left_wrist_pitch_joint, left_wrist_yaw_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint,
    right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint, right_wrist_pitch_joint, right_wrist_yaw_joint]
  control:
    action_scale: [0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25,
      0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25]
    user_torque_limit: [88.0, 88.0, 88.0, 139.0, 50.0, 50.0, 88.0, 88.0, 88.0, 139.0, 50.0, 50.0, 88.0,
      50.0, 50.0, 25.0, 25.0, 25.0, 25.0, 25.0, 5.0, 5.0, 25.0, 25.0, 25.0, 25.0, 25.0, 5.0, 5.0]
    kp: [100.0, 100.0, 100.0, 150.0, 40.0, 40.0, 100.0, 100.0, 100.0, 150.0, 40.0, 40.0, 200.0, 40.0,
      40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
    kd: [2.0, 2.0, 2.0, 4.0, 2.0, 2.0, 2.0, 2.0, 2.0, 4.0, 2.0, 2.0, 5.0, 5.0, 5.0, 1.0, 1.0, 1.0, 1.0,
      1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    default_angle: [-0.1, 0.0, 0.0, 0.3, -0.2, 0.0, -0.1, 0.0, 0.0, 0.3, -0.2, 0.0, 0.0, 0.0, 0.0, 0.3,
      0.25, 0.0, 0.97, 0.15, 0.0, 0.0, 0.3, -0.25, 0.0, 0.97, -0.15, 0.0, 0.0]
    max_vx: 1.0
    max_vy: 0.3
    max_vz: 1.0
  normalization:
    clip_scales: {clip_observations: 100.0, clip_actions: 100.0}
    obs_scales: {ang_vel: 0.25, lin_vel: 1.0, dof_pos: 1.0, dof_vel: 0.05, projected_gravity: 1.0, commands: 1.0}
  size: {actions_size: 29, observations_size: 96, obs_history_length: 5, gait_freq: 1.25, gait_offset: 0.5}
pvp_jax:
  env_name: Unitree-G1-29dof-Velocity
  algorithm: ppo
  srl_method: pvp
  control_dt: 0.02
  onnx: {file: velocity_pvp.onnx, input: obs, output: actions}
  observation:
    size: 485
    terms:
    - [base_ang_vel@0, 3]
    - [projected_gravity@0, 3]
    - [velocity_commands@0, 3]
    - [joint_pos@0, 29]
    - [joint_vel@0, 29]
    - [actions@0, 29]
    - [base_ang_vel@1, 3]
    - [projected_gravity@1, 3]
    - [velocity_commands@1, 3]
    - [joint_pos@1, 29]
    - [joint_vel@1, 29]
    - [actions@1, 29]
    - [base_ang_vel@2, 3]
    - [projected_gravity@2, 3]
    - [velocity_commands@2, 3]
    - [joint_pos@2, 29]
    - [joint_vel@2, 29]
    - [actions@2, 29]
    - [base_ang_vel@3, 3]
    - [projected_gravity@3, 3]
    - [velocity_commands@3, 3]
    - [joint_pos@3, 29]
    - [joint_vel@3, 29]
    - [actions@3, 29]
    - [base_ang_vel@4, 3]
    - [projected_gravity@4, 3]
    - [velocity_commands@4, 3]
    - [joint_pos@4, 29]
    - [joint_vel@4, 29]
    - [actions@4, 29]
    - [gait, 5]
    description: '485 values: 5 frames of 96, newest first (base_ang_vel 3, projected_gravity 3, velocity_commands
      3, joint_pos 29, joint_vel 29, actions 29), then gait 5'
  command_ranges:
    lin_vel_x: [-0.5, 1.0]
    lin_vel_y: [-0.3, 0.3]
    ang_vel_yaw: [-1.0, 1.0]
  gait: {base_frequency: 1.25, frequency_per_vx: 0.25, offset: 0.5, height: 0.12}
