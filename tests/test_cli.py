"""The training CLI, config validation, checkpoint resume, sweeps and plots (CPU)."""

import csv
import glob
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import velocity
from pvp_jax import config as config_lib
from pvp_jax import plot, sweep, train
from pvp_jax.checkpoint import Checkpointer, CheckpointError
from pvp_jax.logger import WALL_CLOCK_FILE, read_metrics, wall_clock_seconds
from pvp_jax.training import make_trainer

ROOT = pathlib.Path(__file__).resolve().parents[1]
POINTMASS = str(ROOT / "experiments" / "pointmass.py")
TINY = {"num_envs": 8, "num_steps": 8, "log.every": 2, "checkpoint.every": 2,
        "network.policy_encoder": (16,), "network.value_encoder": (16,),
        "network.policy_head": (16,), "network.value_head": (16,),
        "srl.pvp.predictor_hidden": 16}


def _tiny(**overrides):
  return train.load_config(POINTMASS, {**TINY, **overrides})


def _records(workdir):
  """Metrics without wall-clock timings, for equality checks."""
  return [{k: v for k, v in r.items() if not k.startswith("perf/")}
          for r in read_metrics(workdir)]


def test_config_errors_name_key_value_and_allowed():
  with pytest.raises(config_lib.ConfigError, match="unknown config key 'srl.cof'"):
    train.load_config(POINTMASS, {"srl.cof": 0.1})
  with pytest.raises(config_lib.ConfigError, match="'srl.data_proportion' got 1.5.*allowed"):
    train.load_config(POINTMASS, {"srl.data_proportion": 1.5})
  with pytest.raises(config_lib.ConfigError, match="'srl.method' got 'byol'.*tsd"):
    train.load_config(POINTMASS, {"srl.method": "byol"})
  with pytest.raises(config_lib.ConfigError, match="'checkpoint.every' got 3.*multiple"):
    train.load_config(POINTMASS, {"log.every": 2, "checkpoint.every": 3})
  with pytest.raises(config_lib.ConfigError, match="'num_envs' got 'many'"):
    train.load_config(POINTMASS, {"num_envs": "many"})
  with pytest.raises(config_lib.ConfigError, match="'env.random_episode_start' got 1.*bool"):
    train.load_config(POINTMASS, {"env.random_episode_start": 1})
  with pytest.raises(config_lib.ConfigError, match="unknown config key .env.overrides.bogus."):
    train.load_config(POINTMASS, {"env.overrides.bogus": 1})
  with pytest.raises(config_lib.ConfigError, match="config file .*nothere.py does not exist"):
    train.load_config(ROOT / "experiments" / "nothere.py")


def test_method_defaults_smoke_and_cpu_fallback():
  assert train.load_config(POINTMASS, {"srl.method": "vae"}).srl.coef == 0.1
  assert train.load_config(POINTMASS, {"srl.method": "pvp"}).srl.coef == 0.5
  assert train.load_config(POINTMASS, {"srl.method": "pvp", "srl.coef": 1.0}).srl.coef == 1.0
  tsd = train.load_config(POINTMASS, {"srl.method": "tsd"})
  assert (tsd.algorithm, tsd.srl.method) == ("tsd", "none")
  smoke = train.load_config(str(ROOT / "experiments" / "velocity.py"), {"smoke": True})
  assert (smoke.num_envs, smoke.num_iterations, smoke.log.every) == (4, 2, 1)
  full = train.load_config_file(str(ROOT / "experiments" / "velocity.py"))
  cpu = config_lib.resolve(full, backend="cpu")
  assert cpu.num_envs == config_lib.CPU_FALLBACK_NUM_ENVS
  gpu = config_lib.resolve(full, backend="gpu")
  assert (gpu.num_envs, gpu.num_iterations) == (4096, 30000)
  assert gpu.env.overrides.physics.impl == "auto"   # MuJoCo Warp on a GPU


def test_g1_experiment_holds_the_walking_recipe():
  """The recipe a walking G1 policy was trained with (docs/envs.md)."""
  import envs
  from envs import velocity
  from robots import g1
  g1_config = train.load_config_file(str(ROOT / "experiments" / "g1_velocity.py"))
  gpu = config_lib.resolve(g1_config, backend="gpu")
  env = gpu.env.overrides
  assert (gpu.num_envs, env.physics.impl) == (8192, "auto")   # MuJoCo Warp on a GPU
  scales = env.reward.scales
  assert (scales.termination, scales.feet_phase, scales.feet_contact_phase) == (-200.0, 1.0, 0.5)
  velocity.validate_config(env, g1.SPEC, has_velocity_limits=True)
  penalised = velocity.joint_pattern_matches(env.reward.joint_deviation_joints,
                                             g1.SPEC.joint_names).any(axis=0)
  free = {n for n, p in zip(g1.SPEC.joint_names, penalised) if not p}
  assert free == {f"{side}_{j}_joint" for side in ("left", "right")
                  for j in ("hip_pitch", "knee", "ankle_pitch", "ankle_roll")}
  # The robot-file defaults, which stood still, stay the env's own.
  default = envs.default_config(gpu.env.name)
  assert (default.physics.impl, default.reward.scales.feet_phase) == ("jax", 0.0)


def test_oli_deploy_recipe_frees_the_joints_of_lateral_steps():
  """experiments/velocity_deploy.py, the shipped Oli policy's recipe (its docstring)."""
  from envs import velocity
  from robots import oli
  deploy = train.load_config_file(str(ROOT / "experiments" / "velocity_deploy.py"))
  paper = train.load_config_file(str(ROOT / "experiments" / "velocity.py"))
  env = deploy.env.overrides
  velocity.validate_config(env, oli.SPEC, has_velocity_limits=True)
  penalised = velocity.joint_pattern_matches(env.reward.joint_deviation_joints,
                                             oli.SPEC.joint_names).any(axis=0)
  free = {n for n, p in zip(oli.SPEC.joint_names, penalised) if not p}
  assert free == {f"{side}_{j}_joint" for side in ("left", "right")
                  for j in ("hip_pitch", "hip_roll", "knee", "ankle_pitch", "ankle_roll")}
  assert env.reward.tracking_lin_vel_sigma < paper.env.overrides.reward.tracking_lin_vel_sigma
  assert env.command.lin_vel_y == (-0.4, 0.4)
  assert env.physics == paper.env.overrides.physics   # the rest is the velocity experiment


def test_run_writes_logs_checkpoints_and_resumes_identically(tmp_path):
  config = _tiny(num_iterations=4)
  full, part = tmp_path / "full", tmp_path / "part"
  train.run(config, full, progress=False)
  records = _records(full)
  assert [r["iteration"] for r in records] == [0, 1, 2, 3]
  assert glob.glob(str(full / "tensorboard" / "seed_0" / "events.out.tfevents*"))
  assert json.loads((full / "run_info.json").read_text())["pvp_jax_version"]
  assert train.is_finished(full) and train.has_checkpoint(full)

  # A run killed after iteration 2, then continued from its checkpoint.
  train.run(_tiny(num_iterations=2), part, progress=False)
  saved = train.saved_config(part)
  saved.num_iterations = 4
  train.run(config_lib.resolve(saved), part, resume=True, progress=False)
  assert _records(part) == records
  clock = [json.loads(line) for line in (part / WALL_CLOCK_FILE).read_text().splitlines()]
  assert [(c["from_iteration"], c["to_iteration"]) for c in clock] == [(0, 2), (2, 4)]
  assert wall_clock_seconds(part) == pytest.approx(sum(c["seconds"] for c in clock))
  assert all(c["seconds"] > 0 for c in clock)
  # The restored state has the fresh state's types, weak types included, so a resume
  # reuses the compiled (and cached) training step rather than compiling it again.
  trainer = make_trainer(config_lib.resolve(saved))
  checkpointer = Checkpointer(part)
  restored, _ = train.start_state(trainer, checkpointer, 0, resume=True)
  checkpointer.close()
  types = lambda state: [(x.shape, x.dtype, x.weak_type) for x in jax.tree.leaves(state)]
  assert types(restored) == types(trainer.init())

  # A corrupted latest checkpoint is reported, and the older one is left intact.
  for f in glob.glob(str(part / "checkpoints" / "4" / "**"), recursive=True):
    if os.path.isfile(f) and os.path.getsize(f) > 0:
      with open(f, "r+b") as fh:
        fh.truncate(2)
  with pytest.raises(CheckpointError, match="unreadable"):
    train.run(config_lib.resolve(saved), part, resume=True, progress=False)
  assert (part / "checkpoints" / "2").is_dir()
  # A checkpoint of another network shape is refused with the differing leaf.
  other = _tiny(num_iterations=4, **{"network.policy_encoder": (8,)})
  with pytest.raises(CheckpointError, match="does not fit.*policy_encoder"):
    train.run(other, full, resume=True, progress=False)


def test_checkpoints_without_env_states_resume_at_new_episodes(tmp_path):
  """checkpoint.env_state=False: the checkpoint holds the learner and the iteration only;
  a resume restores them and resets every env to a new episode, with staggered time-out
  clocks."""
  config = _tiny(num_iterations=2, **{"checkpoint.env_state": False})
  train.run(config, tmp_path, progress=False)
  checkpointer = Checkpointer(tmp_path)
  step, meta = checkpointer.metadata()
  assert step == 2 and meta["env_state"] is False
  assert meta["manifest"] and not [p for p, _, _ in meta["manifest"] if "env_state" in p]
  trainer = make_trainer(config)
  fresh = trainer.init()
  resumed, start = train.start_state(trainer, checkpointer, int(config.seed), resume=True)
  checkpointer.close()
  assert start == 2 and int(resumed.iteration) == 2
  moved = jax.tree.map(lambda a, b: bool(np.any(np.asarray(a) != np.asarray(b))),
                       resumed.learner.params, fresh.learner.params)
  assert any(jax.tree.leaves(moved)), "the checkpoint holds the trained learner"
  assert jax.tree.structure(resumed) == jax.tree.structure(fresh)
  clocks = np.asarray(resumed.env_state.info["steps"])
  assert clocks.min() >= 0 and clocks.max() < 100 and len(set(clocks.tolist())) > 1, clocks
  # Each env's first episode ends by step 100 - clock (a time-out, if nothing came first).
  env, env_state, first_end = trainer.wrapped_env, resumed.env_state, {}
  step = jax.jit(env.step)
  for t in range(1, 101):
    env_state = step(env_state, jnp.zeros((clocks.size, env.action_size)))
    for i in np.flatnonzero(np.asarray(env_state.done)):
      first_end.setdefault(int(i), t)
  assert all(first_end.get(i, 101) <= 100 - c for i, c in enumerate(clocks)), first_end
  # A fresh run starts at staggered clocks with env.random_episode_start only.
  np.testing.assert_array_equal(np.asarray(fresh.env_state.info["steps"]), 0)
  staggered = make_trainer(_tiny(**{"env.random_episode_start": True}))
  state, _ = train.start_state(staggered, None, 0, resume=False)
  assert len(set(np.asarray(state.env_state.info["steps"]).tolist())) > 1
  # seed 1 of a 2-seed run and a run of seed 1 alone (seed_offset) draw the same clocks
  both = make_trainer(_tiny(num_seeds=2, **{"env.random_episode_start": True}))
  later = make_trainer(_tiny(seed_offset=1, **{"env.random_episode_start": True}))
  clocks_both, clocks_later = (
      np.asarray(train.start_state(t, None, 0, resume=False)[0].env_state.info["steps"])
      for t in (both, later))
  np.testing.assert_array_equal(clocks_both[len(clocks_later):], clocks_later)
  # new episodes, not the fresh run's: the key folds in the iteration
  assert not np.array_equal(np.asarray(resumed.env_state.obs["state"]),
                            np.asarray(fresh.env_state.obs["state"]))

  cfg = train.saved_config(tmp_path)
  cfg.num_iterations = 4
  train.run(config_lib.resolve(cfg), tmp_path, resume=True, progress=False)
  records = read_metrics(tmp_path)
  assert [r["iteration"] for r in records] == [0, 1, 2, 3]
  assert records[-1]["env_steps"] == 4 * 8 * 8
  assert train.is_finished(tmp_path)


def test_cli_overrides_and_errors(tmp_path, capsys):
  cmd = [sys.executable, "-m", "pvp_jax.train", f"--config={POINTMASS}",
         f"--workdir={tmp_path / 'cli'}", "--no_progress", "--config.num_iterations=2",
         "--config.log.every=1", "--config.checkpoint.every=1", "--config.num_envs=8",
         "--config.num_steps=8", f"--compilation_cache={tmp_path / 'cache'}",
         "--config.srl.method=simsiam"]
  out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
  assert out.returncode == 0, out.stderr[-3000:]
  assert any((tmp_path / "cache").iterdir()), "no compiled program was cached"
  saved = json.loads((tmp_path / "cli" / "config.json").read_text())
  assert saved["srl"]["method"] == "simsiam" and saved["srl"]["coef"] == 0.5
  assert len(read_metrics(tmp_path / "cli")) == 2
  # The run's metrics.jsonl, plotted per reward term and KPI (the env's metrics, "env/").
  plot.main([str(tmp_path / "cli"), "--terms", "--metric", "env/reward/tracking"])
  plots = tmp_path / "cli" / "plots"
  for term in ("env_reward_tracking", "env_reward_action", "env_kpi_vel_error"):
    assert (plots / f"{term}.png").stat().st_size > 1000, term
  with open(plots / "summary.csv") as f:
    (row,) = csv.DictReader(f)
  assert np.isfinite(float(row["env/kpi/vel_error"])) and np.isfinite(float(row["auc"]))
  capsys.readouterr()
  with pytest.raises(SystemExit) as exit_info:
    plot.main([str(tmp_path / "cli"), "--metric", "env/reward/trackin"])
  err = capsys.readouterr().err
  assert exit_info.value.code == 2 and err.splitlines() == [err.strip()]
  assert "--metric 'env/reward/trackin' is not in the metrics of the runs ['cli']" in err
  assert "'env/reward/tracking'" in err

  # A user input error ends the CLI with its one-line message and status 2.
  for override, message in [
      ("--config.srl.interval=0", "config key 'srl.interval' got 0; allowed: an integer"),
      ("--config.srl.method=pvq", "config key 'srl.method' got 'pvq'; allowed: one of ["),
      ("--config.srl.intervall=2", "--config.srl.intervall: unknown config key "
                                   "'srl.intervall'; allowed here: ['augment', 'coef', "),
      ("--config.num_envs=many", "flag --config.num_envs=many: "),
  ]:
    bad = subprocess.run(cmd[:-1] + [override], capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2, bad.stderr[-3000:]
    assert bad.stderr.splitlines() == [bad.stderr.strip()], bad.stderr[-3000:]
    assert bad.stderr.startswith(f"python -m pvp_jax.train: error: {message}"), bad.stderr


def test_cli_help_succeeds_and_usage_errors_exit_2(tmp_path):
  """--help prints the flags and exits 0 (absl's help flags exit 1); a missing config
  file, a folder that is not a run, an unknown key of a resumed run's config and a
  missing --config are one-line errors."""
  cli = [sys.executable, "-m", "pvp_jax.train", "--compilation_cache="]
  run = tmp_path / "run"
  run.mkdir()
  (run / train.CONFIG_FILE).write_text(config_lib.default_config().to_json())
  out = subprocess.run(cli + ["--help"], capture_output=True, text=True, timeout=600)
  assert out.returncode == 0, out.stderr[-3000:]
  assert "--config" in out.stdout and "--resume" in out.stdout
  for args, message in [
      ([f"--config={tmp_path / 'nothere.py'}"], "config file does not exist"),
      ([f"--resume={tmp_path}"], f"--resume {tmp_path}: no config.json there"),
      ([f"--resume={tmp_path}", "--config.seed=1"], f"--resume {tmp_path}: no config.json"),
      ([f"--resume={run}", "--config.ppo.gama=1"], "unknown config key 'ppo.gama'"),
      ([], "--config is required"),
      ([f"--resume={run}", "--compile_only"], "--compile_only compiles a fresh run's"),
      ([f"--config={POINTMASS}", "--compile_only"], "--compile_only fills the compilation"),
  ]:
    bad = subprocess.run(cli + args, capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2, bad.stderr[-3000:]
    assert bad.stderr.splitlines() == [bad.stderr.strip()], bad.stderr[-3000:]
    assert message in bad.stderr


def _sigterm_once_logged(cmd, metrics: list[pathlib.Path], lines: int,
                         signals: int = 1) -> tuple[str, str]:
  """Runs `cmd`, sends SIGTERM `signals` times to it alone once every file of `metrics`
  holds `lines` lines, and asserts the stopped-run exit status; returns (stdout, stderr)."""
  proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
  deadline = time.monotonic() + 300
  while not all(m.exists() and m.read_text().count("\n") >= lines for m in metrics):
    assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()[-3000:]
    time.sleep(0.2)
  for _ in range(signals):
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.1)
  stdout, stderr = proc.communicate(timeout=120)
  assert proc.returncode == train.STOPPED_EXIT_CODE, stderr[-3000:]
  return stdout, stderr


def test_sigterm_stops_the_cli_with_a_checkpoint_and_resume_continues(tmp_path):
  """A scheduler's SIGTERM (or `timeout`) ends a block, checkpoints it, exits 143; a
  repeated SIGTERM (a scheduler signalling every process of the job) changes nothing."""
  workdir = tmp_path / "run"
  cmd = [sys.executable, "-m", "pvp_jax.train", f"--config={POINTMASS}",
         f"--workdir={workdir}", "--no_progress", "--config.num_iterations=100000",
         "--config.log.every=1", "--config.checkpoint.every=100000",
         "--config.num_envs=8", "--config.num_steps=8", "--compilation_cache="]
  stdout, _ = _sigterm_once_logged(cmd, [workdir / "metrics.jsonl"], lines=2, signals=3)
  checkpointer = Checkpointer(workdir)
  step, meta = checkpointer.metadata()
  checkpointer.close()
  logged = len(read_metrics(workdir))
  assert step == meta["iteration"] == logged >= 2
  assert f"SIGTERM: stopped at iteration {step} with a checkpoint" in stdout
  assert not train.is_finished(workdir) and (workdir / "policy.msgpack").exists()

  # --config.KEY overrides with --resume alone apply to the run's saved config.
  more = subprocess.run([sys.executable, "-m", "pvp_jax.train", f"--resume={workdir}",
                         f"--config.num_iterations={step + 1}", "--no_progress",
                         "--compilation_cache="], capture_output=True, text=True, timeout=600)
  assert more.returncode == 0, more.stderr[-3000:]
  assert [r["iteration"] for r in read_metrics(workdir)] == list(range(step + 1))
  assert train.is_finished(workdir)


def test_sweep_points_seeds_resume_and_plot(tmp_path, capsys):
  args = ["--config", POINTMASS, "--workdir", str(tmp_path), "--seeds", "2",
          "--compilation_cache", "", "--grid", "srl.coef=0.1,0.5",
          "--set", "srl.method=pvp", "--set", "num_iterations=2"]
  args += [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
  assert sweep.main(args) == 0
  assert capsys.readouterr().out.count("min of wall clock over its starts") == 2
  points = sorted(p.name for p in tmp_path.iterdir())
  assert points == ["srl.coef=0.1", "srl.coef=0.5"]
  records = read_metrics(tmp_path / "srl.coef=0.1")
  assert sorted({r["seed"] for r in records}) == [0, 1]
  from pvp_jax.policy import load_policy   # each seed's policy, seed 0 as policy.msgpack
  assert [load_policy(tmp_path / "srl.coef=0.1" / f).metadata["seed"]
          for f in ("policy.msgpack", "policy_seed1.msgpack")] == [0, 1]
  assert json.loads((tmp_path / "srl.coef=0.5" / "config.json").read_text())["srl"]["coef"] == 0.5
  assert sweep.main(args) == 0
  assert capsys.readouterr().out.count("finished, skipped") == 2
  # A point folder continues only its own run: other settings or other seeds in the same
  # --workdir fail before anything runs, naming the key, rather than being skipped.
  for more, message in [(["--set", "ppo.learning_rate=0.01"], "'ppo.learning_rate' = 0.001, this sweep gives 0.01"),
                        (["--set", "seed_offset=2"], "--set seed_offset=K and another")]:
    with pytest.raises(SystemExit):
      sweep.main(args + more)
    err = capsys.readouterr().err
    assert "point srl.coef=0.1: " in err and message in err, err
  assert plot.main([str(tmp_path), "--terms"]) == 0
  assert "note:" not in capsys.readouterr().out  # the points differ in srl.coef alone
  assert (tmp_path / "plots" / "episode_return.png").stat().st_size > 1000
  summary = (tmp_path / "plots" / "summary.md").read_text()
  assert "srl.coef=0.1" in summary and "srl.coef=0.5" in summary
  with open(tmp_path / "plots" / "summary.csv") as f:
    minutes = [float(row["wall_clock_min"]) for row in csv.DictReader(f)]
  assert len(minutes) == 2 and all(m > 0 for m in minutes)


def test_sigterm_stops_an_in_process_sweep_before_its_next_point(tmp_path):
  cmd = [sys.executable, "-m", "pvp_jax.sweep", "--config", POINTMASS, "--workdir",
         str(tmp_path), "--compilation_cache", "", "--grid", "srl.coef=0.1,0.5",
         "--set", "srl.method=pvp", "--set", "num_iterations=100000",
         "--set", "checkpoint.every=100000", "--set", "log.every=1"]
  cmd += [a for k, v in TINY.items() if k not in ("log.every", "checkpoint.every")
          for a in ("--set", f"{k}={v}")]
  stdout, _ = _sigterm_once_logged(cmd, [tmp_path / "srl.coef=0.1" / "metrics.jsonl"],
                                   lines=1)
  assert "the same command continues the sweep" in stdout
  assert train.has_checkpoint(tmp_path / "srl.coef=0.1")
  assert not train.is_finished(tmp_path / "srl.coef=0.1")
  assert not (tmp_path / "srl.coef=0.5").exists()


def test_sweep_bad_point_fails_before_any_run(tmp_path, capsys):
  args = ["--config", POINTMASS, "--workdir", str(tmp_path / "sweep"),
          "--grid", "srl.coef=0.1,0.5", "--grid", "ppo.learnig_rate=1e-3"]
  with pytest.raises(SystemExit) as exit_info:
    sweep.main(args)
  assert exit_info.value.code == 2
  err = capsys.readouterr().err
  assert ("point srl.coef=0.1__ppo.learnig_rate=0.001: unknown config key "
          "'ppo.learnig_rate'; allowed here: [") in err and "'learning_rate'" in err
  assert err.splitlines() == [err.strip()]   # the message alone: no usage, no traceback
  assert not (tmp_path / "sweep").exists()


def test_smoke_run_on_oli_velocity(tmp_path):
  config = train.load_config(str(ROOT / "experiments" / "velocity.py"),
                             {"smoke": True, "srl.method": "pvp"})
  assert config.env.overrides.physics.impl == "auto"
  last = train.run(config, tmp_path, progress=False)
  records = read_metrics(tmp_path)
  assert len(records) == 2
  # srl.interval 50: the SRL term in iteration 0 only; iteration 1 logs no SRL loss
  assert [r["srl/active"] for r in records] == [1.0, 0.0]
  assert np.isfinite(records[0]["srl/loss"]) and records[0]["srl/loss"] != 0.0
  assert "srl/loss" not in records[1] and "ppo/policy_loss" in records[1]
  assert "env/reward/tracking_lin_vel" in last and "srl/loss" not in last
  assert train.has_checkpoint(tmp_path)
  # 'auto' is saved as the backend it chose (MJX-JAX on a CPU), so --resume continues on
  # the same physics
  chosen = velocity.resolve_impl("auto", jax.default_backend(), velocity.warp_installed(),
                                 jax.local_device_count())
  assert train.saved_config(tmp_path).env.overrides.physics.impl == chosen != "auto"


def test_sweep_jobs_run_points_in_subprocesses(tmp_path, capsys):
  cache = tmp_path / "cache"
  args = ["--config", POINTMASS, "--workdir", str(tmp_path / "sweep"), "--jobs", "2",
          "--compilation_cache", str(cache), "--grid", "srl.interval=1,2",
          "--set", "srl.method=vae", "--set", "num_iterations=2"]
  args += [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
  assert sweep.main(args) == 0
  assert capsys.readouterr().out.count("min of wall clock over its starts") == 2
  for point in ("srl.interval=1", "srl.interval=2"):
    assert train.is_finished(tmp_path / "sweep" / point)
    assert len(read_metrics(tmp_path / "sweep" / point)) == 2
  assert any(cache.iterdir()), "the points' processes did not use --compilation_cache"


def test_sweep_compiles_the_next_point_while_one_trains(tmp_path):
  """--compile-ahead on: point 2's programs are compiled by a `train --compile_only`
  subprocess during point 1, and point 2 loads them: the cache then holds one training
  program per point (a point that missed would have written its own, a third)."""
  cache = tmp_path / "cache"
  cmd = [sys.executable, "-m", "pvp_jax.sweep", "--config", POINTMASS, "--workdir",
         str(tmp_path / "sweep"), "--compilation_cache", str(cache), "--compile-ahead", "on",
         "--grid", "srl.coef=0.1,0.5", "--set", "srl.method=pvp", "--set", "num_iterations=2"]
  cmd += [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
  env = {**os.environ, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}  # every program
  out = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
  assert out.returncode == 0, out.stderr[-3000:]
  assert "srl.coef=0.5: compiling ahead, in the background" in out.stdout, out.stdout[-3000:]
  assert "compiling ahead failed" not in out.stdout, out.stdout[-3000:]
  for point in ("srl.coef=0.1", "srl.coef=0.5"):
    assert train.is_finished(tmp_path / "sweep" / point)
  assert len(list(cache.glob("jit__run-*"))) == 2, sorted(p.name for p in cache.iterdir())
  # Grown to more iterations, both points resume from their checkpoints and are not
  # compiled ahead: a restored state has the fresh state's types, so each loads the
  # programs its first start cached (a miss would write a third training program).
  grown = [a if a != "num_iterations=2" else "num_iterations=4" for a in cmd]
  out = subprocess.run(grown, capture_output=True, text=True, timeout=900, env=env)
  assert out.returncode == 0, out.stderr[-3000:]
  assert "compiling ahead" not in out.stdout, out.stdout[-3000:]
  assert len(read_metrics(tmp_path / "sweep" / "srl.coef=0.5")) == 4
  assert len(list(cache.glob("jit__run-*"))) == 2, sorted(p.name for p in cache.iterdir())


def test_sigterm_to_a_jobs_sweep_launcher_stops_its_points(tmp_path):
  """--jobs 2 over three points: SIGTERM to the launcher alone reaches the running points,
  which end their block with a checkpoint; the third never starts; the sweep exits 143."""
  cmd = [sys.executable, "-m", "pvp_jax.sweep", "--config", POINTMASS, "--workdir",
         str(tmp_path), "--jobs", "2", "--compilation_cache", "",
         "--grid", "srl.coef=0.1,0.5,1.0", "--set", "srl.method=pvp",
         "--set", "num_iterations=100000", "--set", "checkpoint.every=100000",
         "--set", "log.every=1", "--set", "cpu_fallback=False"]  # (it caps iterations)
  cmd += [a for k, v in TINY.items() if k not in ("log.every", "checkpoint.every")
          for a in ("--set", f"{k}={v}")]
  running = [tmp_path / p for p in ("srl.coef=0.1", "srl.coef=0.5")]
  stdout, _ = _sigterm_once_logged(cmd, [p / "metrics.jsonl" for p in running], lines=1)
  assert stdout.count("SIGTERM: stopped at iteration") == 2, stdout[-3000:]
  assert "the same command continues the sweep" in stdout
  for point in running:
    assert train.has_checkpoint(point) and not train.is_finished(point)
  assert not (tmp_path / "srl.coef=1.0").exists()
