"""Motion clips for imitation: one npz format, importers, retargeting, validation, and
the libraries shipped under robots/<name>/motions/ (`python -m envs.motions --help`)."""

from envs.motions.clip import MotionClip, MotionError, load_clip, save_clip
from envs.motions.kinematics import RobotKinematics, kinematics
from envs.motions.validate import validate

__all__ = ["MotionClip", "MotionError", "RobotKinematics", "kinematics", "load_clip",
           "save_clip", "validate"]
