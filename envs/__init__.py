"""Environments of pvp_jax (MJX velocity tracking, motion imitation, a cheap pure-JAX
control task for tests), behind one registry."""

from envs.layout import ObsLayout
from envs.registry import apply_overrides, default_config, make, register, registered

__all__ = ["ObsLayout", "apply_overrides", "default_config", "make", "register", "registered"]
