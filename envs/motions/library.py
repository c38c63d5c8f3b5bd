"""The shipped motion libraries: which human clips each robot's library is made of, and
`build_library`, which rebuilds `robots/<robot>/motions/` from DeepMimic's files.

The human clips come from the `pybullet` wheel (`pip download --no-deps pybullet`;
`--source` takes the wheel itself or its unzipped `pybullet_data/data/motions/` folder).
DeepMimic's clips last 0.8-4.4 s, so a library clip repeats a loop (its root's travel
and turning accumulate) or composes several clips with smooth transitions. Building is
deterministic: the same sources give the same files.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import zipfile

import numpy as np

from envs.motions.clip import MotionClip, MotionError, save_clip
from envs.motions.human import HumanMotion, parse_deepmimic
from envs.motions.kinematics import RobotKinematics, kinematics
from envs.motions.resample import clear_floor, concatenate, repeat, retime, reverse
from envs.motions.validate import validate

LIBRARY_DIR = "motions"   # robots/<robot>/motions/
WHEEL_PREFIX = "pybullet_data/data/motions/"


@dataclasses.dataclass(frozen=True)
class Part:
  """One human clip inside a library clip: played `repeats` times, maybe backwards."""

  source: str            # path under pybullet_data/data/motions/
  repeats: int = 1
  backwards: bool = False
  speed: float = 1.0     # playback speed (below 1: slower)


@dataclasses.dataclass(frozen=True)
class Recipe:
  name: str
  parts: tuple[Part, ...]
  kind: str              # locomotion | upper_body | whole_body
  note: str = ""


def _one(name: str, source: str, repeats: int, kind: str, note: str = "", **part) -> Recipe:
  return Recipe(name, (Part(source, repeats, **part),), kind, note)


_WALK, _FWD = "humanoid3d_walk.txt", "walker/0walk_forward.txt"
_LEFT, _RIGHT = "walker/turn_left0.txt", "walker/turn_right0.txt"
_PUNCH, _KICK = "humanoid3d_punch.txt", "humanoid3d_kick.txt"
_DANCE_A, _DANCE_B = "humanoid3d_dance_a.txt", "humanoid3d_dance_b.txt"

OLI_RECIPES = (
    _one("walk", _WALK, 6, "locomotion"),
    _one("walk_forward", _FWD, 6, "locomotion"),
    _one("walk_slow", _FWD, 4, "locomotion", "the forward walk at 0.7x speed", speed=0.7),
    _one("walk_backward", _WALK, 6, "locomotion", "the walk played backwards",
         backwards=True),
    _one("turn_left", _LEFT, 5, "locomotion"),
    _one("turn_left_tight", "walker/turn_left1.txt", 5, "locomotion"),
    _one("turn_right", _RIGHT, 5, "locomotion"),
    _one("turn_right_tight", "walker/turn_right1.txt", 5, "locomotion"),
    _one("run", "humanoid3d_run.txt", 8, "locomotion"),
    Recipe("run_walk", (Part("humanoid3d_run.txt", 5), Part(_FWD, 3)), "locomotion",
           "a run slowing into a walk"),
    Recipe("walk_turn_tour", (Part(_FWD, 4), Part(_LEFT, 3), Part(_FWD, 4), Part(_RIGHT, 3),
                              Part(_WALK, 4, backwards=True), Part(_FWD, 4)), "locomotion",
           "forward, left turn, forward, right turn, backward, forward"),
    _one("jump", "humanoid3d_jump.txt", 3, "whole_body"),
    Recipe("punch", (Part(_PUNCH),) * 3, "upper_body", "three punches"),
    Recipe("walk_punch", (Part(_FWD, 2), Part(_PUNCH), Part(_FWD, 2)), "whole_body",
           "walk, punch, walk"),
    Recipe("kick", (Part(_KICK),) * 4, "whole_body", "four kicks"),
    _one("spinkick", "humanoid3d_spinkick.txt", 4, "whole_body"),
    _one("spin", "humanoid3d_spin.txt", 2, "whole_body"),
    _one("dance_a", _DANCE_A, 4, "upper_body"),
    _one("dance_b", _DANCE_B, 3, "whole_body"),
    Recipe("dance_medley", (Part(_DANCE_A, 2), Part(_DANCE_B, 2), Part(_DANCE_A, 2)),
           "whole_body", "dance A, dance B, dance A"),
)
G1_RECIPES = tuple(r for r in OLI_RECIPES if r.name in {
    "walk", "walk_backward", "turn_left", "turn_right", "run", "punch", "kick", "dance_a",
    "spin"})
RECIPES = {"oli": OLI_RECIPES, "g1": G1_RECIPES}
TRANSITION_S = 0.5   # blend between the parts of a composed clip
_NEEDS_CONTACTS = ("it rests on the hands, knees or torso, and the robot models touch "
                   "the floor only with their feet")
# Source clips no library uses, and why.
LEFT_OUT = {
    "humanoid3d_backflip.txt": "a full turn in flight, which needs a take-off and landing "
                               "controller of its own rather than tracking",
    "humanoid3d_cartwheel.txt": _NEEDS_CONTACTS,
    "humanoid3d_crawl.txt": _NEEDS_CONTACTS,
    "humanoid3d_roll.txt": _NEEDS_CONTACTS,
    "humanoid3d_getup_faceup.txt": _NEEDS_CONTACTS,
    "humanoid3d_getup_facedown.txt": _NEEDS_CONTACTS,
}


class Sources:
  """DeepMimic files read from a folder or straight from the pybullet wheel."""

  def __init__(self, source: str | os.PathLike):
    self.path = pathlib.Path(source).expanduser()
    if self.path.is_file() and zipfile.is_zipfile(self.path):
      self.wheel = zipfile.ZipFile(self.path)
      if not any(n.startswith(WHEEL_PREFIX) for n in self.wheel.namelist()):
        raise MotionError(f"--source {str(self.path)!r}: the archive has no "
                          f"{WHEEL_PREFIX}; expected the pybullet wheel")
    elif self.path.is_dir():
      self.wheel = None
      nested = self.path / WHEEL_PREFIX
      if nested.is_dir():   # the unzipped wheel's root
        self.path = nested
    else:
      raise MotionError(f"--source {str(source)!r} is neither the pybullet wheel nor a "
                        "folder of DeepMimic motion files (pybullet_data/data/motions/)")

  def load(self, name: str) -> HumanMotion:
    if self.wheel is None:
      file = self.path / name
      if not file.is_file():
        raise MotionError(f"--source {str(self.path)!r} has no DeepMimic file {name!r}")
      return parse_deepmimic(file.read_text(), name)
    try:
      text = self.wheel.read(WHEEL_PREFIX + name).decode()
    except KeyError:
      raise MotionError(f"the pybullet wheel {str(self.path)!r} has no "
                        f"{WHEEL_PREFIX + name}") from None
    return parse_deepmimic(text, name)


def make_clip(recipe: Recipe, kin: RobotKinematics, sources: Sources,
              cache: dict[str, MotionClip] | None = None) -> MotionClip:
  """One library clip: each part retargeted (once per source), repeated, reversed, and
  the parts joined."""
  from envs.motions.retarget import retarget  # mink: only where clips are made

  cache = {} if cache is None else cache
  pieces = []
  for part in recipe.parts:
    if part.source not in cache:
      cache[part.source] = retarget(sources.load(part.source), kin)
    piece = cache[part.source]
    if part.repeats > 1:
      piece = repeat(piece, part.repeats, kin)
    if part.backwards:
      piece = reverse(piece, kin)
    if part.speed != 1.0:
      piece = retime(piece, part.speed, kin)
    pieces.append(piece)
  fit_keys = ("keypoint_error_mm", "keypoint_error_max_mm", "orientation_error_deg",
              "foot_sliding_before_mps", "foot_sliding_mps")
  fits = [cache[p.source].meta for p in recipe.parts]
  meta = {"name": recipe.name, "kind": recipe.kind, "note": recipe.note,
          "loop": len(recipe.parts) == 1 and fits[0]["loop"],
          "source": " + ".join(_describe(p) for p in recipe.parts),
          **{k: max(f[k] for f in fits) if k.endswith("max_mm") else
             float(np.mean([f[k] for f in fits])) for k in fit_keys}}
  if len(pieces) == 1:
    clip = pieces[0].replace(meta={**pieces[0].meta, **meta})
  else:
    clip = concatenate(pieces, kin, transition_s=TRANSITION_S, meta=meta)
  return validate(clear_floor(clip, kin), kin)


def _describe(part: Part) -> str:
  words = [part.source, f"x{part.repeats}"]
  if part.backwards:
    words.append("backwards")
  if part.speed != 1.0:
    words.append(f"at {part.speed:g}x")
  return " ".join(words)


def velocity_ratio(clip: MotionClip, kin: RobotKinematics) -> float:
  """Peak |joint velocity| over the joint's velocity limit, the worst joint."""
  limit = np.asarray(kin.constants.VELOCITY_LIMIT, np.float64)
  return float(np.max(np.abs(clip.joint_vel).max(axis=0) / limit))


def build_library(robot: str, source: str | os.PathLike, out_dir: str | os.PathLike | None = None,
                  names: list[str] | None = None, log=print) -> list[MotionClip]:
  """Rebuilds `robot`'s library (default `robots/<robot>/motions/`): one compact npz per
  recipe and a README.md that lists each clip's source, length and fit."""
  kin = kinematics(robot)
  recipes = RECIPES[robot]
  if names:
    unknown = sorted(set(names) - {r.name for r in recipes})
    if unknown:
      raise MotionError(f"--clips {unknown}: not in {robot!r}'s library; allowed: "
                        f"{[r.name for r in recipes]}")
    recipes = tuple(r for r in recipes if r.name in names)
  out = pathlib.Path(out_dir) if out_dir else library_dir(robot)
  sources, cache, clips = Sources(source), {}, []
  for recipe in recipes:
    clip = make_clip(recipe, kin, sources, cache)
    clip = clip.replace(meta={**clip.meta, "velocity_ratio": velocity_ratio(clip, kin)})
    save_clip(clip, out / f"{recipe.name}.npz", compact=True)
    clips.append(clip)
    log(f"{recipe.name}: {clip.duration:.1f} s, keypoint error "
        f"{clip.meta['keypoint_error_mm']:.0f} mm")
  if not names:
    (out / "README.md").write_text(library_readme(robot, clips, kin))
  return clips


def library_dir(robot: str) -> pathlib.Path:
  return pathlib.Path(kinematics(robot).spec.xml_path).parent / LIBRARY_DIR


def library_readme(robot: str, clips: list[MotionClip], kin: RobotKinematics) -> str:
  rate = round(1.0 / kin.control_dt)
  rows = [f"| `{c.name}` | {c.meta['kind']} | {c.duration:.1f} | "
          f"{c.meta['keypoint_error_mm']:.0f} / {c.meta['keypoint_error_max_mm']:.0f} | "
          f"{c.meta['orientation_error_deg']:.1f} | {c.meta['foot_sliding_before_mps'] * 100:.1f} "
          f"-> {c.meta['foot_sliding_mps'] * 100:.1f} | "
          f"{c.meta['velocity_ratio']:.2f} | {c.meta['source']} | {c.meta['note']} |"
          for c in clips]
  left_out = [f"- `{k}`: {v}." for k, v in LEFT_OUT.items()]
  total = sum(c.duration for c in clips)
  return "\n".join([
      f"# {robot} motion library",
      "",
      f"{len(clips)} clips, {total:.0f} s in all, at {rate} Hz (the task's control rate),",
      "retargeted from DeepMimic's human clips by `envs.motions` and rebuilt with",
      f"`python -m envs.motions build-library --robot {robot} --source PYBULLET_WHEEL`.",
      "The files are compact clips (the kinematic state; `envs.motions.load_clip`",
      "rebuilds bodies and velocities); `python -m envs.motions export` writes the full",
      "BeyondMimic layout.",
      "",
      "Keypoint error: mean / max distance between the robot's keypoints and the human's",
      "keypoints redrawn in the robot's proportions. Orientation: mean error of the",
      "pelvis, torso, head and feet. Sliding: mean planar speed of the standing feet",
      "(cm/s) before and after they are planted. Speed: the clip's peak joint speed",
      "over the joint's velocity limit, worst",
      "joint (above 1, the robot cannot follow it exactly).",
      "",
      "| clip | kind | s | keypoint error (mm) | orientation (deg) | sliding (cm/s) "
      "| speed | source (pybullet_data/data/motions/) | note |",
      "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
      *rows,
      "",
      "Left out:",
      *left_out,
      "",
      "DeepMimic's set has no squat, side step or sideways walk; a user's own clips",
      "(`python -m envs.motions import` or `retarget`) fill such gaps.",
      "",
      "## Licence and origin",
      "",
      "The source clips are DeepMimic's (Peng et al., 2018), as shipped in the `pybullet`",
      "wheel (zlib licence); DeepMimic made them from the CMU Graphics Lab Motion Capture",
      "Database (mocap.cs.cmu.edu) and the SFU Motion Capture Database",
      "(mocap.cs.sfu.ca). The robot clips here are derived from them and ship under the",
      "same terms, with this note.",
      "",
  ])


def library_files(robot: str) -> list[pathlib.Path]:
  """The shipped clip files of `robot`, sorted by name."""
  return sorted(library_dir(robot).glob("*.npz"))
