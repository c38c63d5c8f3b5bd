"""Environments of pvp_jax (MJX velocity tracking, motion imitation, a cheap pure-JAX
control task for tests), behind one registry."""

from envs.layout import ObsLayout
from envs.registry import apply_overrides, default_config, make, register, registered

# Task modules register themselves on import.
from envs import tasks as _tasks  # noqa: E402,F401

__all__ = ["ObsLayout", "apply_overrides", "default_config", "make", "register", "registered"]
