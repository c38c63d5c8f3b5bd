"""Retargeting human motion onto the robots, the library builder and the shipped
libraries (CPU, numpy and MuJoCo only)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from envs.motions import MotionError, kinematics, load_clip, validate
from envs.motions.__main__ import main as motions_main
from envs.motions.human import parse_deepmimic
from envs.motions.library import RECIPES, build_library, library_files
from envs.motions.retarget import retarget

FPS = 30.0


def _quat(axis: str, angle: float) -> list[float]:
  return list(Rotation.from_euler(axis, angle).as_quat(scalar_first=True))


def walking_frames(count: int = 40, speed: float = 0.6) -> list[list[float]]:
  """A DeepMimic-layout stroll (y up): the root moves forward along x while the legs
  swing in antiphase about the lateral axis and the knees bend in the swing."""
  frames = []
  for i in range(count):
    t = i / FPS
    phase = 2 * np.pi * t / (count / FPS)
    swing = 0.35 * np.sin(phase)
    frame = [1 / FPS, speed * t, 0.84, 0.0, *_quat("y", 0.0)]
    frame += _quat("z", 0.05) + _quat("z", 0.0)                     # chest, neck
    for side, sign in (("right", 1.0), ("left", -1.0)):
      knee = -0.6 * max(0.0, np.sin(phase * sign))                   # bends in swing
      arm = -0.3 * sign * np.sin(phase)
      leg = [*_quat("z", sign * swing), knee, *_quat("z", -0.5 * knee - sign * swing)]
      frame += leg + _quat("z", arm) + [0.3]                         # shoulder, elbow
    frames.append(frame)
  return frames


def write_motion(path, frames, loop="wrap"):
  path.write_text(json.dumps({"Loop": loop, "Frames": frames}))
  return path


@pytest.fixture(scope="module")
def stroll():
  return parse_deepmimic(json.dumps({"Loop": "wrap", "Frames": walking_frames()}), "stroll.txt")


@pytest.mark.parametrize("robot", ["oli", "g1"])
def test_retarget_fits_within_limits_and_above_the_floor(stroll, robot):
  kin = kinematics(robot)
  clip = retarget(stroll, kin)
  assert clip.fps == pytest.approx(1.0 / kin.control_dt)
  assert clip.duration == pytest.approx(stroll.times[-1], abs=1.0 / clip.fps)
  assert clip.meta["keypoint_error_mm"] < 40.0, clip.meta
  assert clip.meta["orientation_error_deg"] < 10.0, clip.meta
  validate(clip, kin)   # joint limits, names, unit quaternions, soles not under the floor
  soles = kin.sole_heights(kin.forward(kin.clip_qpos(clip)))
  assert soles.min() == pytest.approx(0.0, abs=5e-3)   # grounded: touches, no deeper
  assert clip.meta["foot_sliding_mps"] <= clip.meta["foot_sliding_before_mps"] + 1e-9
  assert clip.meta["foot_sliding_mps"] < 0.05
  travel = clip.root_pos_w[-1, 0] - clip.root_pos_w[0, 0]
  assert travel == pytest.approx(0.6 * stroll.times[-1], rel=0.3)   # scaled by leg length


def test_deepmimic_reader_rejects_bad_files(tmp_path):
  with pytest.raises(MotionError, match="44 numbers"):
    parse_deepmimic(json.dumps({"Frames": [[0.03] * 10, [0.03] * 10]}), "short.txt")
  frames = walking_frames(4)
  frames[1][5] = float("nan")
  with pytest.raises(MotionError, match="frame 1 has a non-finite"):
    parse_deepmimic(json.dumps({"Frames": frames}), "nan.txt")
  with pytest.raises(MotionError, match="not a DeepMimic motion file"):
    parse_deepmimic("{", "broken.txt")


def test_build_library_is_reproducible(tmp_path, stroll):
  source = tmp_path / "motions"
  source.mkdir()
  write_motion(source / "humanoid3d_walk.txt", walking_frames())
  first = build_library("oli", source, tmp_path / "a", names=["walk"], log=lambda _: None)
  second = build_library("oli", source, tmp_path / "b", names=["walk"], log=lambda _: None)
  a, b = load_clip(tmp_path / "a" / "walk.npz"), load_clip(tmp_path / "b" / "walk.npz")
  np.testing.assert_array_equal(a.joint_pos, b.joint_pos)
  np.testing.assert_array_equal(a.body_pos_w, b.body_pos_w)
  assert a.meta == b.meta == first[0].meta == second[0].meta
  assert a.meta["repeats"] == 6 and a.duration == pytest.approx(6 * stroll.times[-1], abs=0.02)
  with pytest.raises(MotionError, match="not in 'oli'"):
    build_library("oli", source, tmp_path / "c", names=["moonwalk"])


def test_cli_retarget_and_inspect(tmp_path, capsys):
  motion = write_motion(tmp_path / "stroll.txt", walking_frames())
  out = tmp_path / "stroll.npz"
  assert motions_main(["retarget", "--robot", "g1", str(motion), "--repeat", "2",
                       "--out", str(out)]) == 0
  assert motions_main(["inspect", str(out)]) == 0
  printed = capsys.readouterr().out
  assert "keypoint_error_mm" in printed and "valid for g1" in printed
  assert motions_main(["inspect", str(tmp_path / "missing.npz")]) == 2
  assert "missing.npz" in capsys.readouterr().err


@pytest.mark.parametrize("robot", ["oli", "g1"])
def test_shipped_library_loads_and_validates(robot):
  files = library_files(robot)
  assert [f.stem for f in files] == sorted(r.name for r in RECIPES[robot])
  kin = kinematics(robot)
  for path in files:
    clip = load_clip(path)
    validate(clip, kin)
    assert clip.fps == pytest.approx(1.0 / kin.control_dt)
    assert 5.0 <= clip.duration <= 43.0, (path.name, clip.duration)
    assert clip.meta["keypoint_error_mm"] < 60.0, (path.name, clip.meta)
  assert len(files) >= (20 if robot == "oli" else 5)
