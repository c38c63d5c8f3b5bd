"""Training over several processes (pvp_jax.distributed): two local CPU processes
(jax.distributed on 127.0.0.1, gloo collectives) train as one process on the same two
devices does, resume from their shared checkpoints, and a process that dies ends the
other with one line instead of a hang; a checkpoint resumes with its own process count
only; device-local minibatches cover the rollout and gather the SRL inputs as by
rollout index (the 2-device comparison is test_training's
test_two_devices_match_one_device)."""

import json
import math
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pvp_jax import train
from pvp_jax.checkpoint import Checkpointer, CheckpointError
from pvp_jax.config import ConfigError, default_config, tiny_config, validate
from pvp_jax.srl import make_method
from pvp_jax.srl.spr import window_valid
from pvp_jax.training import Trainer, minibatches

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
EXPERIMENT = REPO_ROOT / "experiments" / "pointmass.py"
# 4 envs (2 a process) x 8 steps, a checkpoint every 2 iterations.
TINY = ["--config.num_envs=4", "--config.num_steps=8", "--config.ppo.num_minibatches=2",
        "--config.log.every=1", "--config.checkpoint.every=2",
        "--config.log.tensorboard=False", "--config.cpu_fallback=False"]
TIMEOUT = 300   # a bound for a hung launch; the runs take seconds


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    return s.getsockname()[1]


def _env(devices: int = 1) -> dict:
  env = dict(os.environ, JAX_PLATFORMS="cpu",
             PYTHONPATH=str(REPO_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
  env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
  return env


def _launch(workdir, log, *args, devices: int = 1) -> subprocess.Popen:
  cmd = [sys.executable, "-m", "pvp_jax.train", "--config", str(EXPERIMENT),
         f"--workdir={workdir}", "--no_progress", f"--compilation_cache={workdir}.cache",
         *TINY, *args]
  return subprocess.Popen(cmd, cwd=REPO_ROOT, env=_env(devices), stdout=log, stderr=log)


def _two_processes(workdir, tmp_path, name, *args) -> list[subprocess.Popen]:
  port = _free_port()
  return [_launch(workdir, open(tmp_path / f"{name}.{rank}.log", "w"), *args,
                  f"--config.distributed.coordinator=127.0.0.1:{port}",
                  "--config.distributed.num_processes=2",
                  f"--config.distributed.process_id={rank}") for rank in (0, 1)]


def _wait(procs, tmp_path, name) -> None:
  try:
    for rank, proc in enumerate(procs):
      proc.wait(timeout=TIMEOUT)
      log = (tmp_path / f"{name}.{rank}.log").read_text()
      assert proc.returncode == 0, f"{name} {rank}: {log[-3000:]}"
  finally:
    for proc in procs:
      if proc.poll() is None:
        proc.kill()


def _records(workdir) -> list[dict]:
  return [json.loads(line) for line in (pathlib.Path(workdir) / "metrics.jsonl").open()]


def _same(a: float, b: float) -> bool:
  return a == b or (math.isnan(a) and math.isnan(b))


def test_two_processes_train_as_one_resume_and_stop_when_one_dies(tmp_path):
  """The curve of 2 processes x 1 device equals 1 process x 2 devices' (the same mesh
  and env count), through a resume from the checkpoints both processes wrote; process 0
  alone writes the logs (one record per iteration) and the policy. SIGKILL of process 1
  mid-run: process 0's next collective fails, and it exits at once with status 3 and
  one line saying that another process stopped."""
  one, two = tmp_path / "one", tmp_path / "two"
  reference = _launch(one, open(tmp_path / "one.0.log", "w"), "--config.num_iterations=4",
                      devices=2)
  procs = [reference]
  try:
    _wait(_two_processes(two, tmp_path, "first", "--config.num_iterations=2"), tmp_path,
          "first")
    assert train.is_finished(two) and (two / "checkpoints" / "2").is_dir()
    assert (two / "policy.msgpack").is_file()
    assert json.loads((two / "run_info.json").read_text())["num_processes"] == 2
    (two / train.DONE_FILE).unlink()
    # Resumed with more iterations than it will live: process 1 dies after iteration 5.
    procs += _two_processes(two, tmp_path, "resumed", "--config.num_iterations=100000",
                            "--config.checkpoint.every=100000",   # dies between collectives
                            f"--resume={two}", "--config.distributed.heartbeat_timeout=10")
    _wait([reference], tmp_path, "one")
    deadline = time.monotonic() + TIMEOUT
    while len(_records(two)) < 6:
      assert procs[1].poll() is None, (tmp_path / "resumed.0.log").read_text()[-3000:]
      assert time.monotonic() < deadline, "the resumed run logs no iterations"
      time.sleep(0.1)
    procs[2].send_signal(signal.SIGKILL)
    killed = time.monotonic()
    procs[1].wait(timeout=60)
    took = time.monotonic() - killed
  finally:
    for proc in procs:
      if proc.poll() is None:
        proc.kill()

  log = (tmp_path / "resumed.0.log").read_text()
  assert "resumed" in log and "Traceback" not in log, log[-3000:]
  expected, got = _records(one), _records(two)[:4]
  assert [r["iteration"] for r in got] == [0, 1, 2, 3]
  for a, b in zip(expected, got):
    differ = {k: (a[k], b[k]) for k in a if k != "perf/env_steps_per_s" and not _same(a[k], b[k])}
    assert not differ, (a["iteration"], differ)
  assert procs[1].returncode == train.PEER_FAILURE_EXIT_CODE, log[-3000:]
  last = log.strip().splitlines()[-1]
  assert last.startswith("python -m pvp_jax.train: error: process 0 of 2: a computation with "
                         "the other processes failed; another process probably stopped"), last
  assert took < 30, took


def test_a_checkpoint_resumes_with_its_process_count_only(tmp_path):
  checkpointer = Checkpointer(tmp_path)
  state = {"w": np.ones(3, np.float32)}
  checkpointer.save(2, state, {"iteration": 2, "num_processes": 2})  # as 2 processes write
  with pytest.raises(CheckpointError, match=r"written by a run of 2 process\(es\), this run "
                     r"has 1; allowed: resume with distributed.num_processes=2"):
    checkpointer.restore(state)
  checkpointer.save(4, state, {"iteration": 4})
  restored, meta = checkpointer.restore(state)
  assert meta["num_processes"] == 1 and np.array_equal(restored["w"], state["w"])
  checkpointer.close()


@pytest.mark.parametrize("key,value,pattern", [
    ("distributed.coordinator", "localhost", r"'distributed.coordinator' got 'localhost'.*PORT"),
    ("distributed.coordinator", "host:99999", r"port in 1..65535"),
    ("distributed.num_processes", 0, r"'distributed.num_processes' got 0"),
    ("distributed.process_id", -2, r"'distributed.process_id' got -2"),
    ("distributed.heartbeat_timeout", 0, r"'distributed.heartbeat_timeout' got 0"),
    ("ppo.shuffle", "local", r"'ppo.shuffle' got 'local'.*'device'"),
])
def test_distributed_and_shuffle_keys_are_checked(key, value, pattern):
  config = default_config()
  train.set_dotted(config, key, value)
  with pytest.raises(ConfigError, match=pattern):
    validate(config)


def test_a_process_id_beyond_the_count_is_refused():
  config = default_config()
  config.distributed.num_processes, config.distributed.process_id = 2, 2
  with pytest.raises(ConfigError, match=r"'distributed.process_id' got 2; allowed: .*0..1"):
    validate(config)


def test_device_minibatches_hold_each_sample_once_from_its_own_block():
  """Per epoch, the device-local minibatches [M, D, B / D] cover the rollout once, and
  block d's rows are envs of device d's shard; one block is the global permutation."""
  num_steps, num_envs, blocks, minibatches_ = 4, 8, 2, 2
  size = num_steps * num_envs
  idx = minibatches.minibatch_indices(jax.random.PRNGKey(0), size, minibatches_, blocks)
  assert idx.shape == (minibatches_, blocks, size // minibatches_ // blocks)
  flat = np.stack([minibatches.global_indices(i, num_envs) for i in idx])
  assert sorted(flat.reshape(-1).tolist()) == list(range(size))
  env = flat.reshape(minibatches_, blocks, -1) % num_envs
  assert np.all(env[:, 0] < num_envs // blocks) and np.all(env[:, 1] >= num_envs // blocks)
  x = jnp.arange(size).reshape(num_steps, num_envs)   # sample t * N + n holds its own index
  for i, g in zip(idx, flat):
    np.testing.assert_array_equal(minibatches.take(minibatches.to_blocks(x, blocks), i), g)
  one = minibatches.minibatch_indices(jax.random.PRNGKey(0), size, minibatches_, 1)
  np.testing.assert_array_equal(
      one.reshape(-1), jax.random.permutation(jax.random.PRNGKey(0), size))


@pytest.mark.parametrize("method", ["pvp", "spr"])
def test_srl_batches_per_block_equal_those_by_rollout_index(method):
  """The SRL inputs of a device-local minibatch, gathered per block (PvP's privileged
  part, SPR's windows), are the ones gathered by the samples' rollout indices."""
  num_steps, num_envs, blocks = 6, 4, 2
  cfg = tiny_config(method)
  owner = types.SimpleNamespace(method=make_method(cfg.srl), encoder_key="policy_encoder",
                                pvp_columns=(3, 4))
  k = jax.random.split(jax.random.PRNGKey(0), 3)
  x = jax.random.normal(k[0], (num_steps, num_envs, 5))
  done = (jax.random.uniform(k[1], (num_steps, num_envs)) < 0.3).astype(jnp.float32)
  data = ({"privileged_part": x[..., :2]} if method == "pvp" else
          {"x": x, "action": x[..., :2] * 10, "done": done, "valid": window_valid(done, 3)})
  idx = minibatches.minibatch_indices(k[2], num_steps * num_envs, 3, blocks)[1]
  flat = minibatches.global_indices(idx, num_envs)
  encoder_input = x.reshape(-1, 5)[flat]
  per_block = Trainer._srl_batch(owner, {key: minibatches.env_blocks(v, blocks)
                                         for key, v in data.items()},
                                 encoder_input, idx, num_envs // blocks)
  by_index = Trainer._srl_batch(owner, data, encoder_input, flat, num_envs)
  assert set(per_block) == set(by_index)
  for a, b in zip(jax.tree.leaves(per_block), jax.tree.leaves(by_index)):
    np.testing.assert_array_equal(a, b)
