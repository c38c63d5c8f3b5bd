"""The study driver: named sweeps at a fixed env-step budget per point."""

import pytest

from pvp_jax import config, study
from pvp_jax.logger import read_metrics


def test_a_question_trains_every_point_to_the_same_budget_and_resumes(tmp_path, capsys):
  args = ["lambda", "--task", "pointmass", "--workdir", str(tmp_path), "--seeds", "2",
          "--env-steps", "1500", "--compilation_cache", "",
          "--set", "log.every=1", "--set", "checkpoint.every=1", "--set", "cpu_fallback=False"]
  assert study.main(args + ["--dry-run", "--compile-ahead", "off"]) == 0
  out = capsys.readouterr().out
  # PointMass runs 64 envs x 16 steps an iteration: 1500 env steps need 2 iterations.
  assert out.count("2 iterations, 0.0M env steps x 2 seeds") == 3
  assert "--jobs 1 --compile-ahead off --grid" in out   # the sweep's flag, passed on
  assert not list(tmp_path.iterdir())           # a dry run trains nothing
  assert study.main(args) == 0
  points = sorted(p.name for p in (tmp_path / "lambda_pointmass").iterdir())
  assert points == ["srl.coef=0.1", "srl.coef=0.5", "srl.coef=1.0"]
  for point in points:
    records = read_metrics(tmp_path / "lambda_pointmass" / point)
    assert {r["seed"] for r in records} == {0, 1}
    assert max(r["env_steps"] for r in records) == 2 * 64 * 16
  assert study.main(args) == 0
  assert capsys.readouterr().out.count("finished, skipped") == 3
  # A larger budget later: every point continues from its checkpoint to 3 iterations.
  args[args.index("--env-steps") + 1] = "2500"
  assert study.main(args) == 0
  for point in points:
    records = read_metrics(tmp_path / "lambda_pointmass" / point)
    assert [r["iteration"] for r in records if r["seed"] == 0] == [0, 1, 2]


def test_a_point_another_question_trained_is_linked_not_trained_again(tmp_path, capsys):
  args = ["--task", "pointmass", "--workdir", str(tmp_path), "--seeds", "2", "--env-steps",
          "1500", "--compilation_cache", "", "--set", "log.every=1",
          "--set", "checkpoint.every=1", "--set", "cpu_fallback=False"]
  assert study.main(["pvp", *args]) == 0          # PPO and PvP (lambda 0.5)
  capsys.readouterr()
  assert study.main(["lambda", *args, "--dry-run"]) == 0
  out = capsys.readouterr().out
  assert "srl.coef=0.5: the same run as pvp_pointmass/srl.method=pvp" in out
  assert "srl.coef=0.1: the same run" not in out
  assert study.main(["lambda", *args]) == 0
  out = capsys.readouterr().out
  assert "lambda_pointmass/srl.coef=0.5: the same run as pvp_pointmass/srl.method=pvp" in out
  assert out.count("finished, skipped") == 1      # the linked point; the others train
  linked = tmp_path / "lambda_pointmass" / "srl.coef=0.5"
  assert linked.is_symlink()
  assert linked.resolve() == (tmp_path / "pvp_pointmass" / "srl.method=pvp").resolve()
  assert not (tmp_path / "lambda_pointmass" / "srl.coef=0.1").is_symlink()
  assert read_metrics(linked) == read_metrics(tmp_path / "pvp_pointmass" / "srl.method=pvp")
  # a finished run shorter than the budget is not the same run
  args[args.index("--env-steps") + 1] = "2500"
  capsys.readouterr()
  assert study.main(["critic", *args, "--dry-run"]) == 0
  assert "the same run as pvp_pointmass" not in capsys.readouterr().out


def test_runs_that_differ_only_in_how_they_are_kept_train_the_same():
  ppo, pvp = (config.resolve(config.tiny_config(m), "gpu") for m in ("none", "pvp"))
  other = config.from_json(pvp.to_json_best_effort())
  other.checkpoint.keep, other.log.every, other.num_iterations = 7, 2, pvp.num_iterations + 5
  assert config.trains_the_same(other, pvp)
  other.num_iterations = pvp.num_iterations - 1
  assert not config.trains_the_same(other, pvp)           # trained less than asked
  other = config.from_json(pvp.to_json_best_effort())
  other.srl.coef = 0.1
  assert not config.trains_the_same(other, pvp)
  other = config.from_json(ppo.to_json_best_effort())
  other.srl.coef = 0.1                                    # PPO has no SRL loss
  assert config.trains_the_same(other, ppo)
  other.ppo.learning_rate = ppo.ppo.learning_rate * 2
  assert not config.trains_the_same(other, ppo)


def test_bad_study_arguments_fail_in_one_line(tmp_path, capsys):
  with pytest.raises(SystemExit) as e:
    study.main(["nosuchquestion"])
  assert e.value.code == 2
  with pytest.raises(SystemExit) as e:
    study.main(["lambda", "--task", "pointmass", "--env-steps", "0", "--dry-run"])
  assert e.value.code == 2
  assert "--env-steps got 0" in capsys.readouterr().err


def test_points_that_differ_only_in_keys_their_run_ignores_are_one_run(capsys):
  # PPO has no SRL loss, so its srl.interval changes nothing: the methods grid trains it
  # once, named without the interval, and says which point it stands for.
  assert study.main(["methods", "--task", "pointmass", "--set", "cpu_fallback=False",
                     "--dry-run"]) == 0
  out = capsys.readouterr().out
  names = [line.split(":")[0].strip() for line in out.splitlines() if "iterations" in line]
  assert names[0] == "srl.method=none"
  assert len(names) == 1 + 4 * 2            # PPO + each SRL method at T = 1 and T = 50
  assert "srl.method=none__srl.interval=50: the same run as srl.method=none" in out
  assert "9 points" in out
  assert not config.is_inert(config.default_config(), "srl.method")
  pvp = config.with_method_defaults(config.tiny_config("pvp"))
  assert not config.is_inert(pvp, "srl.interval") and not config.is_inert(pvp, "srl.pvp.loss_scale")
  assert config.is_inert(pvp, "srl.vae.beta") and config.is_inert(pvp, "tsd.student_lr")
  # srl.augment counts only where the method's augmentations read it.
  assert config.is_inert(pvp, "srl.augment.mask_prob")
  simsiam = config.with_method_defaults(config.tiny_config("simsiam"))
  simsiam.srl.simsiam.augmentations = ("random_masking", "identity")
  assert not config.is_inert(simsiam, "srl.augment.mask_prob")
  assert config.is_inert(simsiam, "srl.augment.scale_low")
  spr = config.with_method_defaults(config.tiny_config("spr"))
  spr.srl.spr.augmentation = "random_amplitude_scaling"
  assert not config.is_inert(spr, "srl.augment.scale_high")
  assert config.is_inert(spr, "srl.augment.noise_std")


def test_a_budget_is_trained_in_whole_log_blocks(capsys):
  # 1500 env steps are 2 iterations of PointMass's 64 envs x 16 steps, but a block of
  # log.every=10 iterations is the smallest step: a shorter last block would compile a
  # program of its own.
  assert study.main(["pvp", "--task", "pointmass", "--set", "cpu_fallback=False",
                     "--env-steps", "1500", "--dry-run"]) == 0
  assert capsys.readouterr().out.count("10 iterations, 0.0M env steps") == 2
  assert study.main(["pvp", "--task", "pointmass", "--set", "cpu_fallback=False",
                     "--env-steps", "10241", "--dry-run"]) == 0
  assert capsys.readouterr().out.count("20 iterations") == 2


def test_part_of_a_question_keeps_the_names_of_the_whole_question(capsys):
  base = ["methods", "--task", "pointmass", "--set", "cpu_fallback=False", "--dry-run"]
  assert study.main(base + ["--only", "srl.method=none,pvp", "--only", "srl.interval=50"]) == 0
  names = [line.split(":")[0].strip() for line in capsys.readouterr().out.splitlines()
           if "iterations" in line]
  assert names == ["srl.method=none", "srl.method=pvp__srl.interval=50"]
  with pytest.raises(SystemExit) as e:
    study.main(base + ["--only", "srl.coef=0.1"])
  assert e.value.code == 2
  assert "'srl.coef' is not an axis of 'methods'; allowed: srl.method, srl.interval" in (
      capsys.readouterr().err)


def test_more_seeds_of_a_point_later_are_read_as_one_run(tmp_path, capsys):
  # 2 seeds, then a third in another workdir (seed_offset=2): plot reads each point's
  # three seeds as one run, and the later run wrote seed 2's policy under its index.
  from pvp_jax import plot  # noqa: PLC0415
  args = ["pvp", "--task", "pointmass", "--env-steps", "1500", "--compilation_cache", "",
          "--set", "log.every=1", "--set", "checkpoint.every=1", "--set", "cpu_fallback=False"]
  assert study.main([*args, "--workdir", str(tmp_path / "a"), "--seeds", "2"]) == 0
  assert study.main([*args, "--workdir", str(tmp_path / "b"), "--seeds", "1",
                     "--set", "seed_offset=2"]) == 0
  later = tmp_path / "b" / "pvp_pointmass" / "srl.method=pvp"
  assert {r["seed"] for r in read_metrics(later)} == {2}
  assert (later / "policy_seed2.msgpack").exists() and not (later / "policy.msgpack").exists()
  capsys.readouterr()
  assert plot.main([str(tmp_path / "a" / "pvp_pointmass"), str(tmp_path / "b" / "pvp_pointmass"),
                    "--out", str(tmp_path / "plots")]) == 0
  rows = (tmp_path / "plots" / "summary.csv").read_text().splitlines()
  header = rows[0].split(",")
  assert [r.split(",")[header.index("num_seeds")] for r in rows[1:]] == ["3", "3"]
