"""Imports every task module so that each registers its tasks."""
from envs import pointmass  # noqa: F401
from envs import velocity  # noqa: F401
from envs import mimic  # noqa: F401
