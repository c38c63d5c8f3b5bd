"""pvp_jax.bench: variants, rows and JSON on the cheap pointmass task (numbers are not
checked here: performance is measured on the GPU, see docs/performance.md)."""

import gzip
import json
import pathlib
import re
import subprocess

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
    assert row["physics_impl"] is None
    assert "env_sps" not in row              # skipped


@pytest.mark.parametrize("flags, message", [
    (["--variant", "rollout_unroll=2"], "starts with a name"),
    (["--variant", "bad rollout_unroll=0"],
     "variant bad, 8 envs, method 'none': config key 'rollout_unroll' got 0"),
    # the second variant's typo stops the run before the first variant's row runs
    (["--variant", "good", "--variant", "typo ppo.learnig_rate=1e-3"],
     "variant typo, 8 envs, method 'none': unknown config key 'ppo.learnig_rate'; allowed here: ["),
    (["--methods", "none,pvpp"],
     "variant base, 8 envs, method 'pvpp': config key 'srl.method' got 'pvpp'"),
    (["--num-envs", "8,x"], "--num-envs '8,x': allowed: a comma list of integers >= 1"),
    (["--skip", "physic"], "--skip 'physic': allowed: a comma list of physics, env,"),
    (["--rounds", "0"], "--rounds got 0; allowed: an integer >= 1"),
    (["--iterations", "0"], "--iterations got 0; allowed: an integer >= 1"),
    (["--methods", "pvp", "--set", "srl.interval=5", "--iterations", "2"],
     "variant base, 8 envs, method 'pvp': --iterations 2 with config key 'srl.interval' 5: "
     "a timed call must hold whole intervals; allowed: a multiple of 5"),
])
def test_bad_flags_fail_before_compiling(flags, message, tmp_path, capsys):
  out = tmp_path / "bench.json"
  with pytest.raises(SystemExit) as exit_info:
    bench.main(BASE + ["--methods", "none"] + flags + ["--out", str(out)])
  assert exit_info.value.code == 2
  captured = capsys.readouterr()
  assert captured.err.splitlines() == [captured.err.strip()]   # the message alone
  assert captured.err.startswith("python -m pvp_jax.bench: error: ") and message in captured.err
  assert captured.out == "" and not out.exists()   # no row ran


def test_update_only_runs_the_srl_update_on_a_synthetic_rollout(tmp_path):
  out = tmp_path / "bench.json"
  assert bench.main(BASE + ["--methods", "pvp", "--skip", "env,rollout,train",
                            "--out", str(out)]) == 0
  (row,) = json.loads(out.read_text())["rows"]
  assert row["method"] == "pvp" and row["update_sps"] > 0 and "train_sps" not in row


def test_training_calls_hold_whole_srl_intervals_by_default(tmp_path):
  out = tmp_path / "bench.json"
  at = BASE.index("--iterations")
  base = BASE[:at] + BASE[at + 2:]
  assert bench.main(base + ["--methods", "none,pvp", "--skip", "physics,env,rollout,update",
                            "--set", "srl.interval=2", "--out", str(out)]) == 0
  result = json.loads(out.read_text())
  assert result["iterations"] == 2   # the interval: every row runs one SRL iteration a call
  assert [r["method"] for r in result["rows"]] == ["none", "pvp"]


def test_rounds_retime_every_row_in_turn(tmp_path):
  out = tmp_path / "bench.json"
  assert bench.main(BASE + ["--methods", "none,pvp", "--skip", "env,rollout", "--rounds", "3",
                            "--out", str(out)]) == 0
  rows = json.loads(out.read_text())["rows"]
  assert [r["method"] for r in rows] == ["none", "pvp"]
  for row in rows:
    for key in ("update_sps", "train_sps"):
      rounds = row[key + "_rounds"]
      assert len(rounds) == 3 and all(v > 0 for v in rounds)
      assert row[key] == sorted(rounds)[1]   # the median of the rounds


def test_trace_summary_counts_busy_time_once_per_line(tmp_path):
  path = tmp_path / "perfetto_trace.json.gz"
  meta = [{"ph": "M", "pid": 1, "name": "process_name", "args": {"name": "/device:GPU:0"}},
          {"ph": "M", "pid": 1, "tid": 7, "name": "thread_name", "args": {"name": "stream"}}]
  kernels = [{"ph": "X", "pid": 1, "tid": 7, "ts": ts, "dur": dur, "name": name}
             for ts, dur, name in [(0, 100, "loop_add_fusion"), (50, 100, "gemm_fusion_dot_3"),
                                   (400, 100, "loop_add_fusion"),
                                   (600, 40, "sm90_xmma_gemm_f32f32_tf32f32_f32_tn_n"),
                                   (700, 20, "input_reduce_select_fusion"),
                                   (800, 10, "Memset")]]
  with gzip.open(path, "wt") as f:
    json.dump({"traceEvents": meta + kernels}, f)
  (line,) = bench.summarize_trace(str(path)).items()
  assert line[0] == "/device:GPU:0/stream"
  assert line[1]["span_ms"] == 0.81 and line[1]["busy_ms"] == 0.32 and line[1]["events"] == 6
  assert line[1]["top"][:2] == [["loop_add_fusion", 0.2, 2], ["gemm_fusion_dot_3", 0.1, 1]]
  assert line[1]["classes"] == {"loop_fusion": 0.2, "triton_gemm": 0.1, "cublas_gemm": 0.04,
                                "reduce_fusion": 0.02, "other": 0.01}


def test_profile_adds_trace_summaries_to_the_rows(tmp_path):
  out = tmp_path / "bench.json"
  assert bench.main(BASE + ["--methods", "none", "--skip", "env,rollout", "--out", str(out),
                            "--profile", str(tmp_path / "traces")]) == 0
  (row,) = json.loads(out.read_text())["rows"]
  for kind in ("update", "train"):
    lines = row[f"{kind}_profile"]
    assert lines and all(0 < line["busy_ms"] <= line["span_ms"] + 1e-6 for line in lines.values())


def test_suite_plans_are_listed_where_users_look():
  """Every plan of benchmarks/run.sh is in its header, its error line and
  docs/performance.md; an unknown plan exits 2 before touching anything."""
  root = pathlib.Path(__file__).resolve().parents[1]
  script = root / "benchmarks" / "run.sh"
  subprocess.run(["bash", "-n", str(script)], check=True)
  text = script.read_text()
  body = text[text.index("case \"$plan\" in\n  targets)"):]
  plans = re.findall(r"^  ([a-z0-9_]+)\)", body, flags=re.M)
  header = re.findall(r"^#   ([a-z0-9_]+)  ", text, flags=re.M)
  assert len(plans) >= 7 and plans == header, (plans, header)
  run = subprocess.run(["bash", str(script), "no_such_plan", "/nonexistent/results"],
                       capture_output=True, text=True)
  assert run.returncode == 2 and all(p in run.stderr for p in plans), run.stderr
  doc = (root / "docs" / "performance.md").read_text()
  missing = [p for p in plans if f"`{p}`" not in doc]
  assert not missing, f"plans not named in docs/performance.md: {missing}"
