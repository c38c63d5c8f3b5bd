"""LimX Oli velocity tracking for the robot: the paper's task, tuned to track every
command direction closely (forward, backward, lateral, turning, standing).

    python -m pvp_jax.train --config experiments/velocity_deploy.py --config.srl.method=pvp

`experiments/velocity.py` keeps the paper's reward, which trades lateral stepping against
a posture penalty on every joint: its policies follow forward commands but reach about
half of a lateral one. This recipe changes three things and nothing else:
- the posture penalty covers only the joints a gait leaves still (hip yaw, waist, head,
  arms), so hip and ankle roll are free to step sideways;
- a narrower tracking kernel on the planar velocity, so that the last few cm/s of error
  still pay;
- a lateral command range wider than the one the policy is checked on, so that the
  checked commands lie inside what it trained on rather than at its edge.

It trained the shipped policy robots/oli/policies/velocity_pvp (its README: the command
and how it tracks each command direction).
"""

from experiments import velocity


def get_config():
  c = velocity.get_config()
  reward = c.env.overrides.reward
  reward.joint_deviation_joints = ("(left|right)_hip_yaw_joint", "waist_.+", "head_.+",
                                   "(left|right)_(shoulder|elbow|wrist)_.+")
  reward.tracking_lin_vel_sigma = 0.25
  c.env.overrides.command.lin_vel_y = (-0.4, 0.4)
  return c
