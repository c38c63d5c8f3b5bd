"""Shared test configuration: CPU-only JAX, the gpu and warp markers, xdist groups, the
../shared reference folder."""

import os
import pathlib

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
# The suite is bound by XLA's compile time, not by the speed of the programs it runs:
# LLVM's optimisation level 0 compiles the CPU programs faster and loses less run time
# than it saves. Subprocesses that set XLA_FLAGS themselves keep their own.
os.environ["XLA_FLAGS"] = " ".join(
    (os.environ.get("XLA_FLAGS", ""), "--xla_backend_optimization_level=0")).strip()

import atexit  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402

import pytest  # noqa: E402

from pvp_jax import train  # noqa: E402

# Many tests build a fresh trainer or env whose programs equal ones an earlier test of
# the same process compiled (a resumed run, a second point of a sweep, a variant's
# init): JAX's persistent compilation cache, in a folder of this process only, lets
# those load the executable XLA already built for the same program instead of
# compiling it again. The programs and their results are the same; subprocesses keep
# their own settings (no environment change).
_COMPILATION_CACHE = tempfile.mkdtemp(prefix="pvp_jax_test_jax_cache_")
atexit.register(shutil.rmtree, _COMPILATION_CACHE, ignore_errors=True)
train.use_compilation_cache(_COMPILATION_CACHE)   # as the CLI's --compilation_cache

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED_DIR = REPO_ROOT.parent / "shared"


def _has_gpu() -> bool:
  try:
    import jax
    return any(d.platform == "gpu" for d in jax.devices())
  except Exception:  # noqa: BLE001
    return False


def _has_warp() -> bool:
  from envs import physics
  return physics.warp_installed()


# Modules whose module fixtures compile for minutes (a trainer per method, an Oli env, an
# evaluation run): under `pytest -n 2 --dist loadgroup` each module's tests share one
# worker, so each such fixture is built once rather than once per worker.
SHARED_FIXTURE_MODULES = ("test_training", "test_velocity_env", "test_evaluate",
                          "test_export", "test_mimic")


def pytest_collection_modifyitems(config, items):
  """Skips `gpu` tests without a GPU and `warp` tests without MuJoCo Warp (warp-lang);
  groups the tests of each of SHARED_FIXTURE_MODULES on one xdist worker."""
  for item in items:
    module = item.module.__name__.rsplit(".", 1)[-1] if item.module else ""
    if module in SHARED_FIXTURE_MODULES:
      item.add_marker(pytest.mark.xdist_group(module))
  needs = {"gpu": (_has_gpu, "needs a GPU"),
           "warp": (_has_warp, "physics.impl='warp' needs warp-lang")}
  for marker, (available, reason) in needs.items():
    marked = [item for item in items if marker in item.keywords]
    if marked and not available():
      for item in marked:
        item.add_marker(pytest.mark.skip(reason=reason))


@pytest.fixture(scope="session")
def shared_dir() -> pathlib.Path:
  """The read-only vendor/reference folder beside the checkout; tests that compare
  against vendor models skip when it is absent."""
  if not SHARED_DIR.is_dir():
    pytest.skip(f"reference folder {SHARED_DIR} is absent")
  return SHARED_DIR
