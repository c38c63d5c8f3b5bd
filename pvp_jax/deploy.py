"""The robot side of an exported velocity policy, written as its walking controller runs
it: raw sensor readings -> the policy's observation, the policy's action -> joint targets
and torques. numpy only, no JAX: it reads the YAML sidecar `pvp_jax.export` writes
beside the ONNX file, and nothing else of pvp_jax.

    obs_builder = VelocityObservation.from_sidecar("policy.yaml")
    obs = obs_builder(imu_quat, gyro, joint_pos, joint_vel, last_action, command)
    action = onnx_session.run(None, {"obs": obs[None]})[0][0]
    q_des = obs_builder.joint_targets(action)

The convention is LimX's walking controller's (docs/deploy.md): per frame the IMU gyro
(body frame), the gravity direction in the IMU frame, the command (vx, vy, yaw rate), joint
positions minus the default angles, joint velocities and the last action, each times its
observation scale; the newest `obs_history_length` frames first, the history filled with
the first frame; then, if the policy was trained with it, the gait clock (frequency,
offset, height, sin and cos of the phase); everything clipped to +-clip_observations.
"""

from __future__ import annotations

import os
import pathlib
from typing import Any

import numpy as np

# The frame terms of the convention, in order; the sidecar's observation terms must match.
FRAME_TERMS = ("base_ang_vel", "projected_gravity", "velocity_commands", "joint_pos",
               "joint_vel", "actions")
GAIT_TERM, GAIT_SIZE = "gait", 5


def describe_observation(terms: list[tuple[str, int]] | tuple) -> str:
  """A one-line description of an observation layout ((name, size) pairs, e.g.
  ObsLayout.terms): '515 values: 5 frames of 102, newest first (base_ang_vel 3, ...),
  then gait 5' for a history of frames ('name@k' terms), else the terms in order."""
  terms = [(str(n), int(s)) for n, s in terms]
  total = sum(s for _, s in terms)
  frame = [(n.split("@")[0], s) for n, s in terms if n.endswith("@0")]
  if not frame:
    return f"{total} values: " + ", ".join(f"{n} {s}" for n, s in terms)
  frames = len({n.split("@")[1] for n, _ in terms if "@" in n})
  rest = [(n, s) for n, s in terms if "@" not in n]
  text = (f"{total} values: {frames} frames of {sum(s for _, s in frame)}, newest first ("
          + ", ".join(f"{n} {s}" for n, s in frame) + ")")
  return text + "".join(f", then {n} {s}" for n, s in rest)


def projected_gravity(quat_wxyz: np.ndarray) -> np.ndarray:
  """The gravity direction (0, 0, -1) of the world in the frame of an IMU whose
  orientation in the world is the unit quaternion (w, x, y, z): R^T (0, 0, -1)."""
  w, x, y, z = np.asarray(quat_wxyz, np.float64) / np.linalg.norm(quat_wxyz)
  return np.array([2 * (w * y - x * z), -2 * (w * x + y * z), 2 * (x * x + y * y) - 1])


class VelocityObservation:
  """The observation builder of a velocity policy, from its sidecar. Call it once per
  control step, in order; `reset()` before an episode (the next call fills the
  history with its frame and restarts the gait clock)."""

  def __init__(self, sidecar: dict[str, Any]):
    cfg, ours = sidecar["HumanoidRobotCfg"], sidecar["pvp_jax"]
    control, norm, size = cfg["control"], cfg["normalization"], cfg["size"]
    self.joint_names = tuple(cfg["joint_names"])
    self.default_angle = np.asarray(control["default_angle"], np.float64)
    self.action_scale = np.asarray(control["action_scale"], np.float64)
    self.kp, self.kd = (np.asarray(control[k], np.float64) for k in ("kp", "kd"))
    self.torque_limit = np.asarray(control["user_torque_limit"], np.float64)
    scales = norm["obs_scales"]
    self.scales = {k: float(scales[k]) for k in ("ang_vel", "projected_gravity", "commands",
                                                  "dof_pos", "dof_vel")}
    self.clip_observations = float(norm["clip_scales"]["clip_observations"])
    self.clip_actions = float(norm["clip_scales"]["clip_actions"])
    self.history_length = int(size["obs_history_length"])
    self.frame_size = int(size["observations_size"])
    self.ctrl_dt = float(ours["control_dt"])
    self.gait = ours.get("gait")   # None: the policy was trained without the gait term
    n = len(self.joint_names)
    expected = [f"{t}@{k}" for k in range(self.history_length) for t in FRAME_TERMS]
    expected += [GAIT_TERM] if self.gait else []
    names = [t for t, _ in ours["observation"]["terms"]]
    if names != expected or self.frame_size != 9 + 3 * n:
      raise ValueError(f"sidecar observation terms {names} (frame of {self.frame_size}); "
                       f"this builder writes {expected} (frame of {9 + 3 * n})")
    self.size = int(ours["observation"]["size"])
    self.reset()

  @classmethod
  def from_sidecar(cls, path: str | os.PathLike) -> "VelocityObservation":
    import yaml  # noqa: PLC0415

    return cls(yaml.safe_load(pathlib.Path(path).read_text()))

  def reset(self) -> None:
    self._history: list[np.ndarray] = []
    self._phase = 0.0
    self._last_command: np.ndarray | None = None

  def _frequency(self, command: np.ndarray) -> float:
    return self.gait["base_frequency"] + self.gait["frequency_per_vx"] * abs(command[0])

  def frame(self, imu_quat, gyro, joint_pos, joint_vel, last_action, command) -> np.ndarray:
    """One frame (FRAME_TERMS), scaled; sensors as the robot reads them: the IMU's
    orientation quaternion (w, x, y, z) in the world and its gyro (rad/s, IMU frame),
    joint encoders in deploy order (rad, rad/s), the last action sent, the command."""
    s = self.scales
    return np.concatenate([
        np.asarray(gyro, np.float64) * s["ang_vel"],
        projected_gravity(imu_quat) * s["projected_gravity"],
        np.asarray(command, np.float64) * s["commands"],
        (np.asarray(joint_pos, np.float64) - self.default_angle) * s["dof_pos"],
        np.asarray(joint_vel, np.float64) * s["dof_vel"],
        np.asarray(last_action, np.float64)])

  def __call__(self, imu_quat, gyro, joint_pos, joint_vel, last_action, command
               ) -> np.ndarray:
    """The policy input [size] float32 of this control step (see `frame`)."""
    command = np.asarray(command, np.float64)
    frame = self.frame(imu_quat, gyro, joint_pos, joint_vel, last_action, command)
    if not self._history:
      self._history = [frame] * self.history_length
    else:
      self._history = [frame] + self._history[:-1]
      if self.gait:   # the clock ran through the last step at that step's command
        self._phase = (self._phase + self._frequency(self._last_command) * self.ctrl_dt) % 1.0
    self._last_command = command
    parts = list(self._history)
    if self.gait:
      angle = 2 * np.pi * self._phase
      parts.append(np.array([self._frequency(command), self.gait["offset"],
                             self.gait["height"], np.sin(angle), np.cos(angle)]))
    obs = np.clip(np.concatenate(parts), -self.clip_observations, self.clip_observations)
    return obs.astype(np.float32)

  def joint_targets(self, action: np.ndarray) -> np.ndarray:
    """PD position targets: the clipped action times the action scale plus the default
    angles (the last action of the next observation is the clipped action)."""
    action = np.clip(np.asarray(action, np.float64), -self.clip_actions, self.clip_actions)
    return self.default_angle + action * self.action_scale

  def joint_torques(self, targets: np.ndarray, joint_pos: np.ndarray,
                    joint_vel: np.ndarray) -> np.ndarray:
    """The PD loop's torques kp (q_des - q) - kd dq, clipped to the torque limits."""
    tau = self.kp * (targets - np.asarray(joint_pos)) - self.kd * np.asarray(joint_vel)
    return np.clip(tau, -self.torque_limit, self.torque_limit)
