"""Checkpoint manifest checks, JSONL/TensorBoard logging and the plot/summary tool."""

import csv
import glob
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pvp_jax import plot
from pvp_jax.checkpoint import Checkpointer, CheckpointError
from pvp_jax.logger import RunLogger, read_metrics


def _state(n=3):
  return {"params": {"w": jnp.arange(n, dtype=jnp.float32)}, "rng": jax.random.PRNGKey(0),
          "iteration": jnp.array(7, jnp.int32)}


def test_checkpoint_roundtrip_keeps_last_k(tmp_path):
  ck = Checkpointer(tmp_path, max_to_keep=2)
  for step in (1, 2, 3):
    ck.save(step, _state(), {"config": {"a": 1}})
  ck.wait()   # a save returns before its files are written
  assert sorted(ck._manager.all_steps()) == [2, 3]
  restored, meta = ck.restore(_state())
  np.testing.assert_array_equal(restored["params"]["w"], [0, 1, 2])
  assert meta["config"] == {"a": 1}


def test_a_save_keeps_the_state_it_was_given_when_training_donates_it(tmp_path):
  """The training loop donates the state to its next block while the checkpoint of the
  last one is still being written."""
  ck = Checkpointer(tmp_path)
  state = _state(1 << 16)
  ck.save(1, state)
  next_block = jax.jit(lambda t: jax.tree.map(lambda x: x + 1, t), donate_argnums=0)
  jax.block_until_ready(next_block(state))
  assert state["params"]["w"].is_deleted()
  restored, _ = ck.restore(_state(1 << 16))
  np.testing.assert_array_equal(restored["params"]["w"], np.arange(1 << 16))
  assert int(restored["iteration"]) == 7


def test_checkpoint_errors_are_clear(tmp_path):
  with pytest.raises(CheckpointError, match="no checkpoint found"):
    Checkpointer(tmp_path / "empty").restore(_state())
  ck = Checkpointer(tmp_path)
  ck.save(1, _state(3))
  with pytest.raises(CheckpointError, match=r"\['params'\]\['w'\].*shape \[3\].*\[5\]"):
    ck.restore(_state(5))
  ck.save(2, _state(3))
  ck.wait()
  for f in glob.glob(str(tmp_path / "checkpoints" / "2" / "**"), recursive=True):
    if os.path.isfile(f) and os.path.getsize(f) > 0:
      with open(f, "r+b") as fh:
        fh.truncate(3)
  with pytest.raises(CheckpointError, match="unreadable"):
    ck.restore(_state(3))
  # The good checkpoint before it is untouched and still restores.
  restored, _ = ck.restore(_state(3), step=1)
  np.testing.assert_array_equal(restored["params"]["w"], [0, 1, 2])


def _write_run(path, seeds, slope, iterations=10, first_seed=0):
  logger = RunLogger(path)
  for it in range(iterations):
    for seed in range(first_seed, first_seed + seeds):
      logger.log(it, {"env_steps": 100.0 * (it + 1), "episode/return": slope * it + seed,
                      "env/kpi/lin_vel_error": 1.0 / (it + 1), "env/reward/alive": 0.1}, seed=seed)
  logger.close()


def test_logger_jsonl_tensorboard_and_resume(tmp_path):
  _write_run(tmp_path, seeds=2, slope=1.0)
  records = read_metrics(tmp_path)
  assert len(records) == 20 and records[0]["seed"] == 0 and records[1]["seed"] == 1
  assert glob.glob(str(tmp_path / "tensorboard" / "seed_1" / "events.out.tfevents*"))
  RunLogger(tmp_path, resume_iteration=4).close()
  assert max(r["iteration"] for r in read_metrics(tmp_path)) == 3
  # A run killed while writing leaves half a line: readers skip it; a bad line before the
  # end is an error that names the file and the line.
  metrics = tmp_path / "metrics.jsonl"
  complete = metrics.read_text()
  metrics.write_text(complete + '{"iteration": 4, "se')
  assert len(read_metrics(tmp_path)) == 8
  metrics.write_text('{"iteration": 0, "se\n' + complete)
  with pytest.raises(ValueError, match="metrics.jsonl: line 1 is not JSON"):
    read_metrics(tmp_path)


def test_plot_curves_and_summary(tmp_path, capsys):
  _write_run(tmp_path / "a", seeds=2, slope=1.0)
  nan_first = [dict(r, **{"episode/return": float("nan")}) if r["iteration"] == 0 else r
               for r in read_metrics(tmp_path / "a")]
  x, y = plot.curves(nan_first, "episode/return")  # no episode ended at iteration 0
  assert y.shape == (2, 9) and np.isfinite(plot.summarize(x, y, None)["auc"])
  x, y = plot.curves(nan_first[:2], "episode/return")  # no episode ended yet at all
  assert y.shape == (2, 0) and np.isnan(plot.summarize(x, y, 5.0)["steps_to_threshold"])
  _write_run(tmp_path / "b", seeds=2, slope=2.0)
  x, y = plot.curves(read_metrics(tmp_path / "a"), "episode/return")
  assert y.shape == (2, 10) and x[-1] == 1000.0
  s = plot.summarize(x, y, threshold=5.0)
  assert s["final_mean"] == pytest.approx(9.5) and s["final_std"] == pytest.approx(0.5)
  # Seed mean is it + 0.5: first >= 5 at iteration 5, i.e. 600 env steps.
  assert s["steps_to_threshold"] == 600.0
  assert s["auc"] == pytest.approx(5.0)  # the seed mean is linear from 0.5 to 9.5
  assert plot.main([str(tmp_path), "--terms", "--threshold", "5"]) == 0
  assert (tmp_path / "plots" / "episode_return.png").stat().st_size > 1000
  assert (tmp_path / "plots" / "env_kpi_lin_vel_error.png").exists()
  rows = (tmp_path / "plots" / "summary.csv").read_text().splitlines()
  assert rows[0].startswith("run,") and len(rows) == 3
  # curves.csv: per run and seed, block means of the iterations (at each block's last
  # iteration) with the plotted metrics and KPIs; 10 iterations in 4 blocks: 0-1, 2-4,
  # 5-7, 8-9 (seed 0's return is its iteration)
  assert plot.main([str(tmp_path), "--terms", "--points", "4"]) == 0
  with open(tmp_path / "plots" / "curves.csv") as f:
    kept = list(csv.DictReader(f))
  assert [(r["run"], r["seed"], r["iteration"]) for r in kept[:4]] == [
      ("a", "0", "1"), ("a", "0", "4"), ("a", "0", "7"), ("a", "0", "9")]
  assert [float(r["episode/return"]) for r in kept[:4]] == [0.5, 3.0, 6.0, 8.5]
  assert len(kept) == 2 * 2 * 4 and kept[3]["env_steps"] == "1000.0"
  assert "env/kpi/lin_vel_error" in kept[0]
  # An episode metric that is NaN in some iterations of a block is averaged over the rest;
  # a block with none stays NaN.
  rows = plot.thinned_rows("a", nan_first, ["episode/return"], 5)
  assert [r["episode/return"] for r in rows[:2]] == [1.0, 2.5]
  rows = plot.thinned_rows("a", nan_first, ["episode/return"], 10)
  assert np.isnan(rows[0]["episode/return"]) and rows[1]["episode/return"] == 1.0
  with pytest.raises(SystemExit):
    plot.main([str(tmp_path), "--points", "1"])
  # A run stopped at half the steps: every run is summarised over its 500 env steps.
  _write_run(tmp_path / "c", seeds=2, slope=1.0, iterations=5)
  assert plot.main([str(tmp_path)]) == 0
  with open(tmp_path / "plots" / "summary.csv") as f:
    summary = {row["run"]: row for row in csv.DictReader(f)}
  assert float(summary["a"]["env_steps"]) == float(summary["c"]["env_steps"]) == 500.0
  assert float(summary["a"]["run_env_steps"]) == 1000.0
  assert float(summary["a"]["final_mean"]) == float(summary["c"]["final_mean"]) == 4.5
  assert float(summary["a"]["auc"]) == pytest.approx(float(summary["c"]["auc"]))
  # --until: every run read as if it had stopped there, here at 300 env steps.
  assert plot.main([str(tmp_path), "--until", "300"]) == 0
  with open(tmp_path / "plots" / "summary.csv") as f:
    summary = {row["run"]: row for row in csv.DictReader(f)}
  assert float(summary["a"]["run_env_steps"]) == float(summary["c"]["env_steps"]) == 300.0
  assert float(summary["a"]["final_mean"]) == 2.5
  with pytest.raises(SystemExit):
    plot.main([str(tmp_path), "--until", "0"])
  with pytest.raises(SystemExit):  # the runs' first logged iteration is at 100 env steps
    plot.main([str(tmp_path), "--budgets", "50,300"])
  assert "--budgets 50: before the first logged iteration" in capsys.readouterr().err


def test_plot_compares_runs_with_a_baseline_over_seeds(tmp_path, capsys):
  lo, hi = plot.bootstrap_difference([2.0, 2.1, 2.2], [1.0, 1.1, 1.2])[1:]
  assert plot.verdict(lo, hi) == "higher" and 0.8 <= lo < 1.0 < hi <= 1.2
  assert plot.verdict(*plot.bootstrap_difference([1.0, 3.0, 2.0], [2.5, 1.5, 2.0])[1:]) == (
      "within the seed spread")
  assert plot.verdict(*plot.bootstrap_difference([np.nan, np.nan], [1.0, 2.0])[1:]) == "no data"
  # Welch's t: seeds 1, 2, 3 against 4, 5, 6 differ by -3 with a standard error of
  # sqrt(2/3) on 4 degrees of freedom (t = 2.776): [-5.267, -0.733]. The bootstrap's
  # interval of the same seeds is narrower, [-4.333, -1.667].
  low, high, p = plot.welch_difference([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
  assert (low, high) == pytest.approx((-5.2670, -0.7330), abs=1e-3) and 0.01 < p < 0.05
  assert plot.bootstrap_difference([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])[1:] == pytest.approx(
      (-4.333, -1.667), abs=1e-3)
  assert plot.verdict(*plot.welch_difference([2.0, 2.1, 2.2], [1.0, 1.1, 1.2])[:2]) == "higher"
  assert plot.verdict(*plot.welch_difference([2.0, 2.6, 1.6], [1.0, 1.1, 1.2])[:2]) == (
      "within the seed spread")  # the bootstrap would call it higher
  assert plot.verdict(*plot.bootstrap_difference([2.0, 2.6, 1.6], [1.0, 1.1, 1.2])[1:]) == "higher"
  assert np.isnan(plot.welch_difference([1.0, np.nan], [1.0, 2.0])).all()  # one finite seed
  # Seeds for 80% power at 5%: Cohen's tables give 17, 26 and 64 a group for effect sizes
  # 1, 0.8 and 0.5 (seeds -1, 0, 1 have std 1, ddof 1); no difference is never found.
  seeds = np.array([-1.0, 0.0, 1.0])
  assert [plot.seeds_for_power(seeds + d, seeds) for d in (1.0, 0.8, 0.5)] == [17, 26, 64]
  assert plot.seeds_for_power(seeds, seeds) == np.inf
  assert np.isnan(plot.seeds_for_power([1.0, 1.0], [1.0, 1.0]))  # no spread
  # Benjamini-Hochberg over the 4 comparisons, by hand: p sorted 0.01, 0.03, 0.04, 0.2
  # times 4 / rank is 0.04, 0.06, 0.0533, 0.2, then the running minimum from the largest.
  # The baseline's row and a NaN p are not comparisons.
  rows = [{"run": r, "welch_p": p} for r, p in [("base", 1.0), ("a", 0.01), ("b", 0.04),
                                                 ("c", 0.03), ("d", 0.2), ("e", np.nan)]]
  plot.add_welch_q(rows, "base")
  q = [row["welch_q"] for row in rows]
  assert np.isnan(q[0]) and np.isnan(q[-1])
  assert q[1:5] == pytest.approx([0.04, 0.16 / 3, 0.16 / 3, 0.2])
  # steps to a threshold: seed 1 (slope 3) reaches 9.5 at the 5th point, the mean of both
  # seeds at the 6th, seed 0 (slope 1) never: a resample of seed 0 alone is infinitely late
  x, y = np.arange(1, 11) * 100.0, np.array([np.arange(10) * 1.0, np.arange(10) * 3.0])
  assert plot.steps_to(x, y, 9.5) == 600.0
  assert plot.steps_to_interval(x, y, 9.5) == (500.0, np.inf)
  # Seeds of "b" end at 18 and 19 (slope 2), of "a" at 9 and 10: b is higher; "a" is the
  # baseline and within its own spread.
  _write_run(tmp_path / "a", seeds=2, slope=1.0)
  _write_run(tmp_path / "b", seeds=2, slope=2.0)
  assert plot.main([str(tmp_path), "--baseline", "a", "--column", "env/reward/alive"]) == 0
  with open(tmp_path / "plots" / "summary.csv") as f:
    summary = {row["run"]: row for row in csv.DictReader(f)}
  assert summary["b"]["verdict"] == "higher" and summary["a"]["verdict"] == "within the seed spread"
  assert summary["b"]["welch_verdict"] == "higher" and float(summary["b"]["welch_p"]) < 0.05
  assert float(summary["b"]["vs_baseline"]) == pytest.approx(18.5 - 9.5)
  # b's seed mean (2 it + 0.5) first reaches a's final 9.5 at iteration 5: 600 env steps.
  assert float(summary["b"]["steps_to_baseline_final"]) == 600.0
  assert float(summary["b"]["steps_to_baseline_final_high"]) == 600.0  # every resample, too
  assert float(summary["a"]["env/reward/alive"]) == pytest.approx(0.1)
  assert "baseline: `a`" in (tmp_path / "plots" / "summary.md").read_text()
  for bad in (["--baseline", "c"], ["--column", "env/reward/nosuch"]):
    with pytest.raises(SystemExit):
      plot.main([str(tmp_path), *bad])
    assert "allowed: one of" in capsys.readouterr().err
  # --budgets: the same comparison at each budget, as --until would make it, in one table
  assert plot.main([str(tmp_path), "--baseline", "a", "--budgets", "1000,300"]) == 0
  with open(tmp_path / "plots" / "budgets.csv") as f:
    rows = {(float(row["budget"]), row["run"]): row for row in csv.DictReader(f)}
  assert float(rows[300.0, "b"]["final_mean"]) == 4.5 and float(rows[300.0, "a"]["final_mean"]) == 2.5
  assert float(rows[1000.0, "b"]["vs_baseline"]) == pytest.approx(18.5 - 9.5)
  table = (tmp_path / "plots" / "budgets.md").read_text()
  assert "| b | 4.5 +- 0.5 | 18.5 +- 0.5 |" in table and "| b | +2 [" in table
  assert "with Welch's t 95% interval" in table
  # q over the table's 2 comparisons (b at each budget): each at most twice its p
  for budget in (300.0, 1000.0):
    b = rows[budget, "b"]
    assert float(b["welch_p"]) <= float(b["welch_q"]) <= 2 * float(b["welch_p"])
    assert f"(p {float(b['welch_p']):.2g}, q {float(b['welch_q']):.2g})" in table
  assert rows[300.0, "a"]["welch_q"] == "nan"
  for bad in ("0", "300,lots"):
    with pytest.raises(SystemExit):
      plot.main([str(tmp_path), "--budgets", bad])
    assert f"--budgets: '{bad}': allowed: env-step counts > 0" in capsys.readouterr().err


def test_plot_reads_back_a_committed_curves_csv_beside_new_runs(tmp_path, capsys):
  # curves.csv of a sweep with run "a" (all 10 iterations kept), then plotted again beside a
  # new sweep folder holding "b": the summary compares them as if "a" were a folder.
  _write_run(tmp_path / "old" / "a", seeds=2, slope=1.0)
  assert plot.main([str(tmp_path / "old"), "--points", "10"]) == 0
  committed = tmp_path / "old" / "plots" / "curves.csv"
  _write_run(tmp_path / "new" / "b", seeds=2, slope=2.0)
  assert plot.main([str(tmp_path / "new"), str(committed), "--baseline", "a"]) == 0
  with open(tmp_path / "new" / "plots" / "summary.csv") as f:
    summary = {row["run"]: row for row in csv.DictReader(f)}
  assert float(summary["a"]["final_mean"]) == 9.5 and summary["b"]["verdict"] == "higher"
  assert float(summary["b"]["vs_baseline"]) == pytest.approx(18.5 - 9.5)
  assert summary["a"]["wall_clock_min"] == "nan"  # a CSV keeps no wall clock
  # the same run name in two sources, and a CSV that plot did not write, name the files
  with pytest.raises(SystemExit):
    plot.main([str(tmp_path / "old"), str(committed)])
  assert "'a' is in both" in capsys.readouterr().err
  # Other seeds of a point, trained later (seed_offset) in another folder, are the same
  # run: seeds 0, 1 of "a" and seed 2 make one run of 3 seeds; the CSV's seeds too. A key
  # added to the config since the first seeds ran (so absent from their config) is no
  # difference: the older run trained what its default trains.
  def config(**keys):
    return json.dumps({"srl": {"method": "pvp"}, "num_seeds": 2, "seed_offset": 0,
                       "checkpoint": {"keep": 3}, **keys})
  _write_run(tmp_path / "more" / "a", seeds=1, slope=1.0, first_seed=2)
  (tmp_path / "old" / "a" / "config.json").write_text(config())
  (tmp_path / "more" / "a" / "config.json").write_text(
      config(num_seeds=1, seed_offset=2, checkpoint={"keep": 1},
             env={"random_episode_start": False}))
  for first in (str(tmp_path / "old"), str(committed)):
    assert plot.main([first, str(tmp_path / "more"), "--out", str(tmp_path / "merged")]) == 0
    with open(tmp_path / "merged" / "summary.csv") as f:
      (row,) = csv.DictReader(f)
    assert row["num_seeds"] == "3" and float(row["final_mean"]) == pytest.approx(10.0)
  # --seeds reads those seeds of every run only: seeds 0, 1 are what "old" held alone
  assert plot.main([str(tmp_path / "old"), str(tmp_path / "more"), "--seeds", "1,0",
                    "--out", str(tmp_path / "first")]) == 0
  with open(tmp_path / "first" / "summary.csv") as f:
    (row,) = csv.DictReader(f)
  assert row["num_seeds"] == "2" and float(row["final_mean"]) == pytest.approx(9.5)
  capsys.readouterr()
  with pytest.raises(SystemExit):
    plot.main([str(tmp_path / "old"), "--seeds", "0,2"])
  assert "some runs lack some of these seeds ({'a': [2]})" in capsys.readouterr().err
  (tmp_path / "more" / "a" / "config.json").write_text(
      config(num_seeds=1, seed_offset=2, srl={"method": "vae"}))
  with pytest.raises(SystemExit):  # not other seeds of the same point
    plot.main([str(tmp_path / "old"), str(tmp_path / "more")])
  assert "differ in config key 'srl.method' ('pvp' against 'vae')" in capsys.readouterr().err
  # SOURCE#RUN reads only the runs named: "a" trained again beside the committed "a" is
  # compared with the committed one under another name; a run name not there is an error
  _write_run(tmp_path / "again" / "a", seeds=2, slope=3.0)
  _write_run(tmp_path / "again" / "c", seeds=2, slope=2.0)
  assert plot.main([f"{tmp_path / 'again'}#c", f"{committed}#a", "--baseline", "a"]) == 0
  with open(tmp_path / "again" / "plots" / "summary.csv") as f:
    assert [row["run"] for row in csv.DictReader(f)] == ["c", "a"]
  with pytest.raises(SystemExit):
    plot.main([str(tmp_path / "again"), f"{committed}#b"])
  assert "no run ['b']" in capsys.readouterr().err
  other = tmp_path / "other.csv"
  other.write_text("x,y\n1,2\n")
  with pytest.raises(SystemExit):
    plot.main([str(other)])
  assert "other.csv: not a curves.csv" in capsys.readouterr().err
  other.write_text("run,seed,iteration,env_steps\na,0,0,lots\n")
  with pytest.raises(SystemExit):
    plot.main([str(other)])
  assert "other.csv: line 2: could not convert" in capsys.readouterr().err


def test_plot_names_config_keys_that_differ_beyond_the_run_names(tmp_path, capsys):
  # Two sweep points that differ in their named key, in bookkeeping, in a key one of them
  # lacks (added since the other ran) and (unnamed) in the physics backend: only the
  # backend is reported.
  for name, impl, every in (("srl.method=none", "warp", 10), ("srl.method=pvp", "jax", 20)):
    _write_run(tmp_path / name, seeds=2, slope=1.0)
    method = name.partition("=")[2]
    env = {"overrides": {"physics": {"impl": impl}}}
    if method == "pvp":
      env["random_episode_start"] = False
    (tmp_path / name / "config.json").write_text(json.dumps(
        {"srl": {"method": method, "coef": 0.1}, "env": env,
         "log": {"every": every}, "num_iterations": every}))
  assert plot.main([str(tmp_path)]) == 0
  notes = [line for line in capsys.readouterr().out.splitlines() if line.startswith("note:")]
  assert notes == ["note: the runs differ in env.overrides.physics.impl: "
                   "srl.method=none: 'warp', srl.method=pvp: 'jax'"]
  assert "`env.overrides.physics.impl`" in (tmp_path / "plots" / "summary.md").read_text()
  assert plot.config_differences({"srl.method=none": tmp_path / "srl.method=none",
                                  "from_csv": None}) == {}
  (tmp_path / "srl.method=pvp" / "config.json").write_text('{"srl": ')  # cut off
  with pytest.raises(SystemExit):
    plot.main([str(tmp_path)])
  assert "config.json: not a config written by pvp_jax.train" in capsys.readouterr().err
