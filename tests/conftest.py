"""Shared test configuration: CPU-only JAX, GPU marker, the ../shared reference folder."""

import os
import pathlib

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED_DIR = REPO_ROOT.parent / "shared"


def _has_gpu() -> bool:
  try:
    import jax
    return any(d.platform == "gpu" for d in jax.devices())
  except Exception:  # noqa: BLE001
    return False


def pytest_collection_modifyitems(config, items):
  if _has_gpu():
    return
  skip = pytest.mark.skip(reason="needs a GPU")
  for item in items:
    if "gpu" in item.keywords:
      item.add_marker(skip)


@pytest.fixture(scope="session")
def shared_dir() -> pathlib.Path:
  """The read-only vendor/reference folder beside the checkout; tests that compare
  against vendor models skip when it is absent."""
  if not SHARED_DIR.is_dir():
    pytest.skip(f"reference folder {SHARED_DIR} is absent")
  return SHARED_DIR
