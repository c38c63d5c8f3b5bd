"""Human motion -> robot clip by differential inverse kinematics (`mink`, QP solver
`daqp`), in the manner of GMR (General Motion Retargeting).

1. Keypoint targets in the robot's proportions: the hip centre follows the human's,
   scaled by the ratio of leg lengths; rigid parts (pelvis, hips, shoulders) keep the
   robot's own offsets, turned with the human's pelvis or torso; each limb bone points
   where the human's points, with the robot's bone length. Orientation targets for the
   pelvis, torso, head and feet are the human's world orientations (both skeletons
   stand with these frames aligned to the world in their zero pose).
2. IK per frame, warm-started from the previous one, within the joint limits, with a
   weak pull toward the stand pose.
3. Grounding: the clip is lifted so that its lowest sole touches the floor and nothing
   goes below it.
4. Stance feet: where a foot is low and slow it is held flat on the floor at one place
   and the frames are solved again, which removes foot sliding.

The result is resampled to the robot's control rate; the clip's meta keeps the fit:
keypoint position error (mm), orientation error (deg) and stance-foot sliding (m/s).
"""

from __future__ import annotations

import dataclasses

import mink
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from envs.motions.clip import MotionClip, MotionError
from envs.motions.human import ORIENTED, HumanMotion
from envs.motions.kinematics import RobotKinematics, quats, rotations
from envs.motions.resample import States, build, clear_floor, sample_states, uniform_times

SIDES = ("left", "right")
# (child, parent) limb bones whose direction comes from the human
_LIMBS = tuple((f"{s}_{c}", f"{s}_{p}") for s in SIDES
               for c, p in (("knee", "hip"), ("foot", "knee"), ("elbow", "shoulder"),
                            ("hand", "elbow")))


@dataclasses.dataclass(frozen=True)
class RetargetSettings:
  """Weights and thresholds of the retargeter; the defaults suit both robots."""

  position_cost: float = 1.0          # per keypoint, relative
  pelvis_position_cost: float = 5.0
  foot_position_cost: float = 5.0
  orientation_cost: dict = dataclasses.field(default_factory=lambda: {
      "pelvis": 2.0, "torso": 1.0, "head": 0.2, "left_foot": 1.0, "right_foot": 1.0})
  posture_cost: float = 0.02          # pull toward the stand pose
  smoothness_cost: float = 0.1        # pull toward the previous frame's joints
  damping: float = 1e-3
  first_frame_iterations: int = 200
  iterations: int = 20
  tolerance: float = 1e-5             # stop a frame's iterations below this step (rad, m)
  stance_height: float = 0.05         # m: a sole this low ...
  stance_speed: float = 0.3           # m/s: ... and this slow in the plane stands
  stance_min_frames: int = 3
  stance_cost: float = 20.0           # foot position and orientation cost while standing
  stance_blend_frames: int = 3        # source frames to ease a foot onto its anchor


@dataclasses.dataclass(frozen=True)
class Targets:
  positions: dict[str, np.ndarray]      # keypoint -> [T, 3]
  orientations: dict[str, np.ndarray]   # oriented keypoint -> [T, 4]


def _unit(v: np.ndarray) -> np.ndarray:
  return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def rest_keypoints(kin: RobotKinematics) -> dict[str, np.ndarray]:
  """Keypoint positions of the robot in its zero pose (joints at 0, root upright)."""
  q = np.array(kin.model.qpos0, np.float64)[None]
  poses = kin.forward(q)
  return {k: poses.body_pos[0, kin.body_id(b)] for k, b in kin.keypoint_bodies.items()}


def robot_targets(human: HumanMotion, kin: RobotKinematics) -> Targets:
  """The human's keypoints redrawn with the robot's proportions (step 1 above)."""
  rest = rest_keypoints(kin)
  missing = sorted(set(rest) - set(human.positions))
  if missing:
    raise MotionError(f"{human.name}: the human motion lacks keypoints {missing} that "
                      f"{kin.robot!r} retargets")
  h = human.positions
  bone = lambda child, parent, src: np.linalg.norm(src[child] - src[parent], axis=-1)
  leg = lambda src: sum(bone(f"left_{c}", f"left_{p}", src) for c, p in
                        (("knee", "hip"), ("foot", "knee")))
  scale = float(leg(rest) / np.median(leg(h)))
  pelvis_rot = rotations(human.orientations["pelvis"])
  torso_rot = rotations(human.orientations["torso"])
  hip_mid_rest = 0.5 * (rest["left_hip"] + rest["right_hip"])
  hip_mid = scale * 0.5 * (h["left_hip"] + h["right_hip"])
  out = {"pelvis": hip_mid + pelvis_rot.apply(rest["pelvis"] - hip_mid_rest)}
  for s in SIDES:
    out[f"{s}_hip"] = hip_mid + pelvis_rot.apply(rest[f"{s}_hip"] - hip_mid_rest)
  human_hip_mid = 0.5 * (h["left_hip"] + h["right_hip"])
  out["torso"] = hip_mid + np.linalg.norm(rest["torso"] - hip_mid_rest) * _unit(
      h["torso"] - human_hip_mid)
  if "head" in rest:
    out["head"] = out["torso"] + np.linalg.norm(rest["head"] - rest["torso"]) * _unit(
        h["head"] - h["torso"])
  for s in SIDES:
    out[f"{s}_shoulder"] = out["torso"] + torso_rot.apply(rest[f"{s}_shoulder"] - rest["torso"])
  for child, parent in _LIMBS:   # parents come first in _LIMBS
    out[child] = out[parent] + np.linalg.norm(rest[child] - rest[parent]) * _unit(
        h[child] - h[parent])
  orientations = {k: human.orientations[k] for k in ORIENTED if k in rest}
  return Targets({k: out[k] for k in rest}, orientations)


class _Solver:
  """mink tasks for one robot; `solve` moves the configuration onto one frame's targets."""

  def __init__(self, kin: RobotKinematics, settings: RetargetSettings):
    self.kin, self.settings = kin, settings
    self.configuration = mink.Configuration(kin.model)
    self.tasks: dict[str, mink.FrameTask] = {}
    for key, body in kin.keypoint_bodies.items():
      self.tasks[key] = mink.FrameTask(
          frame_name=body, frame_type="body", position_cost=self.position_cost(key),
          orientation_cost=settings.orientation_cost.get(key, 0.0), lm_damping=1.0)
    self.posture = mink.PostureTask(kin.model, cost=settings.posture_cost)
    self.posture.set_target(kin.default_qpos)
    self.previous = mink.PostureTask(kin.model, cost=settings.smoothness_cost)
    self.limits = [mink.ConfigurationLimit(kin.model)]

  def position_cost(self, key: str) -> float:
    s = self.settings
    if key == "pelvis":
      return s.pelvis_position_cost
    return s.foot_position_cost if key.endswith("_foot") else s.position_cost

  def set_foot_cost(self, key: str, standing: float) -> None:
    """Costs of a foot task between swinging (0) and standing (1)."""
    s = self.settings
    task = self.tasks[key]
    blend = lambda free: free + standing * (s.stance_cost - free)
    task.set_position_cost(blend(self.position_cost(key)))
    task.set_orientation_cost(blend(s.orientation_cost.get(key, 0.0)))

  def solve(self, positions: dict, orientations: dict, iterations: int) -> np.ndarray:
    for key, task in self.tasks.items():
      quat = orientations.get(key, np.array([1.0, 0.0, 0.0, 0.0]))
      task.set_target(mink.SE3(np.r_[quat, positions[key]]))
    self.previous.set_target(self.configuration.q)
    tasks = [*self.tasks.values(), self.posture, self.previous]
    for _ in range(iterations):
      velocity = mink.solve_ik(self.configuration, tasks, 1.0, "daqp",
                               damping=self.settings.damping, limits=self.limits)
      self.configuration.integrate_inplace(velocity, 1.0)
      if np.max(np.abs(velocity)) < self.settings.tolerance:
        break
    return self.configuration.q.copy()


def _solve_all(solver: _Solver, targets: Targets, start: np.ndarray,
               stance: np.ndarray | None = None) -> np.ndarray:
  s = solver.settings
  t = next(iter(targets.positions.values())).shape[0]
  solver.configuration.update(start)
  out = np.empty((t, solver.kin.model.nq))
  for i in range(t):
    if stance is not None:
      for f, side in enumerate(SIDES):
        solver.set_foot_cost(f"{side}_foot", float(stance[i, f]))
    out[i] = solver.solve({k: v[i] for k, v in targets.positions.items()},
                          {k: v[i] for k, v in targets.orientations.items()},
                          s.first_frame_iterations if i == 0 else s.iterations)
  return out


def _runs(column: np.ndarray):
  """(start, end) of each run of True in a boolean column."""
  edges = np.flatnonzero(np.diff(np.r_[0, column.astype(int), 0]))
  return zip(edges[::2], edges[1::2])


def stance_mask(sole_height: np.ndarray, foot_pos: np.ndarray, times: np.ndarray,
                settings: RetargetSettings) -> np.ndarray:
  """[T, 2] feet that stand: sole below `stance_height` and planar speed below
  `stance_speed`, in runs of at least `stance_min_frames` frames."""
  speed = np.linalg.norm(np.gradient(foot_pos[..., :2], times, axis=0), axis=-1)
  mask = (sole_height < settings.stance_height) & (speed < settings.stance_speed)
  for f in range(mask.shape[1]):
    for start, end in list(_runs(mask[:, f])):
      if end - start < settings.stance_min_frames:
        mask[start:end, f] = False
  return mask


def _planted(targets: Targets, feet: np.ndarray, foot_quat: np.ndarray, stance: np.ndarray,
             ankle_height: np.ndarray, blend_frames: int) -> tuple[Targets, np.ndarray]:
  """Targets with each standing foot held still and flat on the floor (its mean planar
  position over the stance, its ankle at the flat-foot height, its mean heading), and
  the [T, 2] weight of standing. The weight ramps over `blend_frames` frames on either
  side of a stance, so a foot eases onto and off its anchor instead of jumping."""
  positions, orientations = dict(targets.positions), dict(targets.orientations)
  t = stance.shape[0]
  weights = np.zeros(stance.shape)
  ramp = np.arange(1, blend_frames + 1) / (blend_frames + 1)
  for f, side in enumerate(SIDES):
    key = f"{side}_foot"
    pos, rot = positions[key].copy(), rotations(orientations[key])
    quat = quats(rot)
    for start, end in _runs(stance[:, f]):
      anchor = np.r_[feet[start:end, f, :2].mean(axis=0), ankle_height[f]]
      x_axis = rotations(foot_quat[start:end, f]).apply([1.0, 0.0, 0.0])
      flat = Rotation.from_euler("z", np.arctan2(x_axis[:, 1].mean(), x_axis[:, 0].mean()))
      lo, hi = max(0, start - blend_frames), min(t, end + blend_frames)
      w = np.ones(hi - lo)
      w[:start - lo] = ramp[blend_frames - (start - lo):]
      w[len(w) - (hi - end):] = ramp[::-1][:hi - end]
      span = slice(lo, hi)
      keep = w >= weights[span, f]   # overlapping ramps: the stronger stance wins
      w = np.where(keep, w, weights[span, f])
      weights[span, f] = w
      blended = pos[span] * (1 - w[:, None]) + anchor * w[:, None]
      pos[span] = np.where(keep[:, None], blended, pos[span])
      for i in np.flatnonzero(keep):
        q = Slerp([0.0, 1.0], Rotation.concatenate([rot[lo + i], flat]))([w[i]])
        quat[lo + i] = quats(q)[0]
    positions[key], orientations[key] = pos, quat
  return Targets(positions, orientations), weights


def _sliding(feet: np.ndarray, stance: np.ndarray, times: np.ndarray) -> float:
  """Mean planar speed (m/s) of the feet over their stance frames."""
  if not stance.any():
    return 0.0
  speed = np.linalg.norm(np.gradient(feet[..., :2], times, axis=0), axis=-1)
  return float(speed[stance].mean())


def _fit(kin: RobotKinematics, qpos: np.ndarray, targets: Targets) -> dict[str, float]:
  poses = kin.forward(qpos)
  pos_err = np.stack([np.linalg.norm(poses.body_pos[:, kin.body_id(kin.keypoint_bodies[k])]
                                     - v, axis=-1) for k, v in targets.positions.items()])
  ang_err = np.stack([
      (rotations(poses.body_quat[:, kin.body_id(kin.keypoint_bodies[k])]).inv()
       * rotations(v)).magnitude() for k, v in targets.orientations.items()])
  return {"keypoint_error_mm": float(1e3 * pos_err.mean()),
          "keypoint_error_max_mm": float(1e3 * pos_err.max()),
          "orientation_error_deg": float(np.degrees(ang_err.mean()))}


def retarget(human: HumanMotion, kin: RobotKinematics,
             settings: RetargetSettings = RetargetSettings(),
             fps: float | None = None) -> MotionClip:
  """`human` as a clip of `kin`'s robot at `fps` (default: the robot's control rate)."""
  targets = robot_targets(human, kin)
  solver = _Solver(kin, settings)
  start = kin.default_qpos.copy()
  start[kin.root_qpos:kin.root_qpos + 3] = targets.positions["pelvis"][0]
  start[kin.root_qpos + 3:kin.root_qpos + 7] = targets.orientations["pelvis"][0]
  first = _solve_all(solver, targets, start)
  if human.loop:
    # Solve the cycle again from where it ended, so that its start continues its end
    # on the same IK branch (`repeat` closes what the source's loop leaves open).
    start[kin.qpos_index] = first[-1, kin.qpos_index]
    first = _solve_all(solver, targets, start)

  # Ground the first pass, then plant the standing feet and solve again.
  poses = kin.forward(first)
  lift = -kin.lowest_body_point(poses).min()
  shifted = Targets({k: v + [0.0, 0.0, lift] for k, v in targets.positions.items()},
                    targets.orientations)
  first[:, kin.root_qpos + 2] += lift
  poses = kin.forward(first)
  foot_ids = [kin.body_id(kin.keypoint_bodies[f"{s}_foot"]) for s in SIDES]
  feet, foot_quat = poses.body_pos[:, foot_ids], poses.body_quat[:, foot_ids]
  stance = stance_mask(kin.sole_heights(poses), feet, human.times, settings)
  sliding_before = _sliding(feet, stance, human.times)
  rest = kin.forward(np.array(kin.model.qpos0, np.float64)[None])
  ankle_height = (rest.body_pos[0, foot_ids, 2] - kin.sole_heights(rest)[0])
  planted, weights = _planted(shifted, feet, foot_quat, stance, ankle_height,
                              settings.stance_blend_frames)
  second = _solve_all(solver, planted, first[0], weights)

  feet = kin.forward(second).body_pos[:, foot_ids]
  meta = {
      "name": human.name, "source": human.source, "loop": human.loop,
      **_fit(kin, second, shifted),
      "stance_fraction": float(stance.mean()),
      "foot_sliding_before_mps": sliding_before,
      "foot_sliding_mps": _sliding(feet, stance, human.times),
  }
  fps = fps or 1.0 / kin.control_dt
  root_pos, root_quat, joint_pos = kin.split_qpos(second)
  states = sample_states(human.times, States(root_pos, root_quat, joint_pos),
                         uniform_times(0.0, human.times[-1], fps))
  return clear_floor(build(kin, fps, states, meta), kin)
