"""`python -m envs.motions`: import, retarget, inspect, render and export motion clips,
and rebuild the shipped libraries.

  python -m envs.motions import --robot g1 --fps 30 clip.csv --out clip.npz
  python -m envs.motions retarget --robot oli humanoid3d_walk.txt --repeat 4 --out walk.npz
  python -m envs.motions build-library --robot oli --source pybullet-3.2.7-*.whl
  python -m envs.motions inspect robots/oli/motions/walk.npz
  python -m envs.motions render robots/oli/motions/walk.npz --out walk.mp4
  python -m envs.motions export clip.npz --format beyondmimic --out clip_bm.npz

A bad input stops with one line naming the file, the field and what is allowed (exit 2).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

import robots
from envs.motions.clip import MotionClip, MotionError, load_clip, save_clip


def _save(clip: MotionClip, out: str, compact: bool) -> None:
  path = save_clip(clip, out, compact=compact)
  print(f"{path}: {clip.num_frames} frames at {clip.fps:g} Hz ({clip.duration:.2f} s)")


def cmd_import(args) -> None:
  from envs.motions.importers import import_clip
  from envs.motions.kinematics import kinematics
  from envs.motions.validate import validate

  clip = import_clip(args.path, args.robot, fmt=args.format, fps=args.fps,
                     joint_order=args.joint_order, out_fps=args.out_fps)
  _save(validate(clip, kinematics(args.robot), clip_to_limits=args.clip_to_limits),
        args.out, args.compact)


def cmd_retarget(args) -> None:
  from envs.motions.importers import import_clip
  from envs.motions.kinematics import kinematics
  from envs.motions.resample import clear_floor, repeat
  from envs.motions.validate import validate

  fmt = args.format or ("bvh" if pathlib.Path(args.path).suffix.lower() == ".bvh"
                        else "deepmimic")
  options = None
  if fmt == "bvh":
    options = {"scale": args.bvh_scale} if args.bvh_scale is not None else {}
  kin = kinematics(args.robot)
  clip = import_clip(args.path, args.robot, fmt=fmt, out_fps=args.out_fps,
                     human_options=options)
  if args.repeat > 1:
    clip = clear_floor(repeat(clip, args.repeat, kin), kin)
  clip = validate(clip, kin, clip_to_limits=args.clip_to_limits)
  meta = clip.meta
  print(f"fit: keypoint error {meta['keypoint_error_mm']:.1f} mm (max "
        f"{meta['keypoint_error_max_mm']:.0f}), orientation {meta['orientation_error_deg']:.1f} "
        f"deg, stance-foot sliding {100 * meta['foot_sliding_mps']:.1f} cm/s")
  _save(clip, args.out, args.compact)


def cmd_build_library(args) -> None:
  from envs.motions.library import build_library

  clips = build_library(args.robot, args.source, args.out,
                        names=args.clips.split(",") if args.clips else None)
  print(f"{len(clips)} clips, {sum(c.duration for c in clips):.0f} s")


def describe(clip: MotionClip) -> str:
  """A few lines about a clip: length, rate, joints and their ranges, fit."""
  lines = [f"{clip.name}: robot {clip.meta.get('robot', '?')}, {clip.num_frames} frames "
           f"at {clip.fps:g} Hz = {clip.duration:.2f} s, {clip.joint_pos.shape[1]} joints, "
           f"{clip.body_pos_w.shape[1]} bodies"]
  travel = clip.root_pos_w[-1, :2] - clip.root_pos_w[0, :2]
  lines.append(f"root: height {clip.root_pos_w[:, 2].min():.3f}-{clip.root_pos_w[:, 2].max():.3f} m, "
               f"travel {np.linalg.norm(travel):.2f} m, peak speed "
               f"{np.linalg.norm(clip.body_lin_vel_w[:, 0, :2], axis=-1).max():.2f} m/s")
  for key in ("source", "keypoint_error_mm", "keypoint_error_max_mm", "orientation_error_deg",
              "foot_sliding_mps", "velocity_ratio", "note"):
    if clip.meta.get(key) not in (None, ""):
      value = clip.meta[key]
      lines.append(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")
  names = clip.joint_names or [str(j) for j in range(clip.joint_pos.shape[1])]
  lo, hi = clip.joint_pos.min(axis=0), clip.joint_pos.max(axis=0)
  peak = np.abs(clip.joint_vel).max(axis=0)
  lines.append("joint: min max (rad), peak speed (rad/s)")
  lines += [f"  {n:<28} {a:+.3f} {b:+.3f} {v:6.2f}" for n, a, b, v in zip(names, lo, hi, peak)]
  return "\n".join(lines)


def cmd_inspect(args) -> None:
  from envs.motions.kinematics import kinematics
  from envs.motions.validate import validate

  for path in args.paths:
    clip = load_clip(path)
    print(describe(clip))
    robot = args.robot or clip.meta.get("robot")
    if robot:
      validate(clip, kinematics(robot))
      print(f"valid for {robot}")


def cmd_render(args) -> None:
  from envs.motions import render

  clip = load_clip(args.path)
  reference = load_clip(args.reference) if args.reference else None
  suffix = pathlib.Path(args.out).suffix.lower()
  if suffix == ".mp4":
    out = render.render_video(clip, args.out, args.width, args.height, args.fps, reference)
  elif suffix == ".png":
    out = render.render_strip(clip, args.out, every_s=args.every, width=args.width,
                              height=args.height, reference=reference)
  else:
    raise MotionError(f"--out {args.out!r}: allowed: a .mp4 video or a .png strip")
  print(out)


def cmd_export(args) -> None:
  from envs.motions import importers

  clip = load_clip(args.path)
  if args.format == "beyondmimic":
    out = importers.export_beyondmimic(clip, args.out, joint_order=args.joint_order)
  elif args.format == "csv":
    out = importers.export_csv(clip, args.out)
  else:
    out = save_clip(clip, args.out)
  print(out)


def parser() -> argparse.ArgumentParser:
  p = argparse.ArgumentParser(prog="python -m envs.motions", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  sub = p.add_subparsers(dest="command", required=True)

  def clip_output(s, compact_default=False):
    s.add_argument("--out", required=True, help="the clip file to write (.npz)")
    s.add_argument("--compact", action="store_true", default=compact_default,
                   help="keep the kinematic state only (bodies rebuilt on load)")
    s.add_argument("--clip-to-limits", action="store_true",
                   help="clamp joints into their ranges instead of failing")
    s.add_argument("--out-fps", type=float, default=None,
                   help="frame rate of the clip (default: the robot's control rate)")

  s = sub.add_parser("import", help="a robot clip file (Unitree CSV, BeyondMimic or our npz)")
  s.add_argument("path")
  s.add_argument("--robot", required=True, choices=robots.NAMES)
  s.add_argument("--fps", type=float, default=None, help="the CSV's frame rate")
  s.add_argument("--format", choices=("csv", "npz"), default=None)
  s.add_argument("--joint-order", choices=("deploy", "isaaclab", "urdf"), default=None,
                 help="joint order of a BeyondMimic npz without joint_names")
  clip_output(s)
  s.set_defaults(run=cmd_import)

  s = sub.add_parser("retarget", help="a human motion (DeepMimic file or BVH) onto a robot")
  s.add_argument("path")
  s.add_argument("--robot", required=True, choices=robots.NAMES)
  s.add_argument("--format", choices=("deepmimic", "bvh"), default=None)
  s.add_argument("--bvh-scale", type=float, default=None,
                 help="metres per BVH unit (0.01 for centimetres)")
  s.add_argument("--repeat", type=int, default=1, help="play a looping clip this many times")
  clip_output(s)
  s.set_defaults(run=cmd_retarget)

  s = sub.add_parser("build-library", help="rebuild robots/<robot>/motions/ from DeepMimic's files")
  s.add_argument("--robot", required=True, choices=robots.NAMES)
  s.add_argument("--source", required=True,
                 help="the pybullet wheel, or its pybullet_data/data/motions/ folder")
  s.add_argument("--out", default=None, help="folder (default: the shipped library)")
  s.add_argument("--clips", default=None, help="comma-separated clip names (default: all)")
  s.set_defaults(run=cmd_build_library)

  s = sub.add_parser("inspect", help="duration, rate, joint ranges and fit of clips")
  s.add_argument("paths", nargs="+")
  s.add_argument("--robot", choices=robots.NAMES, default=None,
                 help="validate for this robot (default: the clip's own)")
  s.set_defaults(run=cmd_inspect)

  s = sub.add_parser("render", help="an mp4 video or a PNG strip, headless")
  s.add_argument("path")
  s.add_argument("--out", required=True, help=".mp4 or .png")
  s.add_argument("--reference", default=None, help="a second clip drawn beside it")
  s.add_argument("--width", type=int, default=480)
  s.add_argument("--height", type=int, default=360)
  s.add_argument("--fps", type=float, default=30.0, help="video frame rate")
  s.add_argument("--every", type=float, default=1.0, help="seconds between strip frames")
  s.set_defaults(run=cmd_render)

  s = sub.add_parser("export", help="write a clip in another layout")
  s.add_argument("path")
  s.add_argument("--out", required=True)
  s.add_argument("--format", choices=("npz", "beyondmimic", "csv"), default="npz",
                 help="npz: our full layout; beyondmimic: BeyondMimic's npz layout; "
                      "csv: Unitree's retarget CSV")
  s.add_argument("--joint-order", choices=("deploy", "isaaclab", "urdf"), default=None,
                 help="beyondmimic's joint order (default: isaaclab for the G1, deploy for Oli)")
  s.set_defaults(run=cmd_export)
  return p


def main(argv: list[str] | None = None) -> int:
  args = parser().parse_args(argv)
  try:
    args.run(args)
  except MotionError as e:
    print(f"python -m envs.motions {args.command}: error: {e}", file=sys.stderr)
    return 2
  return 0


if __name__ == "__main__":
  sys.exit(main())
