"""pvp_jax.bench: variants, rows and JSON on the cheap pointmass task (numbers are not
checked here: performance is measured on the GPU, see docs/benchmarks.md)."""

import json

import pytest

from pvp_jax import bench

BASE = ["--config", "experiments/pointmass.py", "--num-envs", "8", "--repeats", "1",
        "--iterations", "1", "--set", "cpu_fallback=False", "--set", "num_steps=4",
        "--set", "ppo.num_minibatches=2"]


def test_variants_are_measured_in_one_process_and_written(tmp_path):
  out = tmp_path / "bench.json"
  assert bench.main(BASE + ["--methods", "none", "--skip", "env", "--variant", "short",
                            "--variant", "unrolled rollout_unroll=2", "--out", str(out)]) == 0
  result = json.loads(out.read_text())
  assert [r["variant"] for r in result["rows"]] == ["short", "unrolled"]
  assert result["variants"] == {"short": {}, "unrolled": {"rollout_unroll": 2}}
  for row in result["rows"]:
    assert row["rollout_sps"] > 0 and row["train_sps"] > 0 and row["compile_s"] >= 0
    assert row["update_sps"] > 0
    assert "physics_sps" not in row          # the pointmass has no MJX model
    assert "env_sps" not in row              # skipped


def test_bad_variant_and_override_fail_before_compiling():
  with pytest.raises(ValueError, match="starts with a name"):
    bench.main(BASE + ["--variant", "rollout_unroll=2"])
  with pytest.raises(Exception, match="rollout_unroll"):
    bench.main(BASE + ["--variant", "bad rollout_unroll=0"])


def test_update_only_runs_the_srl_update_on_a_synthetic_rollout(tmp_path):
  out = tmp_path / "bench.json"
  assert bench.main(BASE + ["--methods", "pvp", "--skip", "env,rollout,train",
                            "--out", str(out)]) == 0
  (row,) = json.loads(out.read_text())["rows"]
  assert row["method"] == "pvp" and row["update_sps"] > 0 and "train_sps" not in row
