"""Motion imitation: LimX-Oli-31dof-Mimic and Unitree-G1-29dof-Mimic. The task is
`task.py`, its config (defaults beside their checks) `config.py`, the clips on the device
and the start bins `reference.py`; clips themselves come from envs.motions."""

from envs.mimic.config import g1_config, oli_config, validate_config
from envs.mimic.task import PROPRIO_TERMS, MimicEnv
from envs.registry import register

__all__ = ["MimicEnv", "PROPRIO_TERMS", "g1_config", "oli_config", "validate_config"]

register("LimX-Oli-31dof-Mimic", MimicEnv, oli_config)
register("Unitree-G1-29dof-Mimic", MimicEnv, g1_config)
