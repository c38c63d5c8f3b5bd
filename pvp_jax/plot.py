"""Learning curves (mean +- std over seeds, shaded) and a summary table for a sweep.

    python -m pvp_jax.plot SOURCE [SOURCE ...] [--metric episode/return] [--terms]
        [--threshold X] [--baseline srl.method=none] [--column env/reward/action_smoothness]
        [--until N] [--budgets N,N] [--seeds K,K] [--out DIR]

A SOURCE is a sweep folder holding one folder per grid point (or itself a run folder),
each with the long-format `metrics.jsonl` of pvp_jax.logger, or a `curves.csv` that an
earlier plot wrote: its runs are read back at the iterations it kept, so committed raw
curves (docs/bench/) can be re-plotted and compared with new runs. `SOURCE#RUN,RUN` reads
only the runs named. Runs of one name in two sources with other seeds are one run: more
seeds of a point, trained later with `seed_offset`; `--seeds K,K` reads only those seeds
of every run (what a point's first seeds said before more were trained, say). The summary
compares runs over the env steps that all of them reached (a run stopped early would
otherwise have its final value and AUC taken earlier in training than the others'); the
plots show every run whole. Each run's `wall_clock_min` is the wall-clock of every train.run call on its
folders (build, compile, training, checkpoints; every part of a stopped and resumed run).
`curves.csv` keeps the curves themselves small enough to commit: every run's seeds as
`--points` block means over even blocks of iterations (each at its block's last
iteration), with the plotted metrics, the `--column` metrics and the KPIs.

With `--baseline RUN` each run's final value is compared with the baseline's: the
difference of the seed means with a 95% percentile bootstrap interval (seeds resampled
within each run), and a verdict that calls a run higher or lower only where that interval
excludes 0. With 3 seeds a run has 10 distinct resamples, so the interval is coarse:
it decides nothing that the seeds themselves do not separate. Welch's t-test gives a
second interval, wider at few seeds, with its verdict and p-value (`welch_*`): a
difference that both intervals exclude 0 from is the firmer finding. `welch_q` is that
p-value adjusted (Benjamini-Hochberg) over the call's comparisons (with `--budgets`, over
every budget's), since among many comparisons some p < 0.05 come by chance.
`seeds_for_power` plans more seeds: the seeds a run at which a t-test would find the
observed difference 4 times in 5, were it and the seeds' spread the true ones. The summary
also gives the env steps each run took to reach the baseline's final value (its
seed-mean curve's first crossing, with a bootstrap interval over seeds as above).
`--budgets N,N` makes the same comparison at each budget (`budgets.md`, `budgets.csv`):
sample efficiency as the final value at fixed env steps.
"""

from __future__ import annotations

import argparse
import csv
import json
import pathlib
import sys
from typing import Any, Callable, NoReturn, Sequence

import ml_collections
import numpy as np

from pvp_jax.config import SEED_KEYS, flat_dict, is_bookkeeping, overridden_keys, run_differences
from pvp_jax.logger import METRICS_FILE, read_metrics, wall_clock_seconds

X_KEY = "env_steps"
DEFAULT_METRIC = "episode/return"
# The trainer logs the env's metrics under "env/": its reward terms and KPIs.
KPI_PREFIX = "env/kpi/"
REWARD_PREFIX = "env/reward/"
PROG = "python -m pvp_jax.plot"
USAGE_ERROR_EXIT_CODE = 2  # as pvp_jax.train's (not imported: it would load JAX)
CONFIG_FILE = "config.json"  # the resolved config pvp_jax.train writes to a run folder
RUN_SELECTOR = "#"  # SOURCE#RUN,RUN: only those runs of SOURCE


def find_runs(root: pathlib.Path) -> dict[str, pathlib.Path]:
  """Run folders under `root` (itself, or its subfolders holding metrics), by name."""
  if (root / METRICS_FILE).exists():
    return {root.name: root}
  runs = {p.name: p for p in sorted(root.iterdir()) if (p / METRICS_FILE).exists()}
  if not runs:
    raise FileNotFoundError(f"no {METRICS_FILE} in {root} or its subfolders")
  return runs


def read_curves_csv(path: pathlib.Path) -> dict[str, list[dict]]:
  """The runs of a `curves.csv` (as `thinned_rows` wrote it), as metric records by run name;
  empty cells and "nan" are NaN, as the metrics of iterations before an episode ended."""
  with open(path, newline="") as f:
    reader = csv.DictReader(f)
    missing = {"run", "seed", "iteration", X_KEY} - set(reader.fieldnames or ())
    if missing:
      raise ValueError(f"{path}: not a curves.csv of {PROG}: no column {sorted(missing)} "
                       f"(columns: {reader.fieldnames})")
    runs: dict[str, list[dict]] = {}
    for line, row in enumerate(reader, start=2):
      name = row.pop("run")
      try:
        record = {k: float(v) if v not in ("", None) else float("nan") for k, v in row.items()}
      except ValueError as e:
        raise ValueError(f"{path}: line {line}: {e}; allowed: numbers or nan") from None
      record["seed"], record["iteration"] = int(record["seed"]), int(record["iteration"])
      runs.setdefault(name, []).append(record)
  return runs


def read_sources(sources: Sequence[str]) -> tuple[dict[str, list[dict]],
                                                  dict[str, list[pathlib.Path]]]:
  """(records by run name, run folders by run name: none for a run read from a CSV) of
  every source. A run name that two sources share is one run where their seeds differ
  (a run with `seed_offset` trained more seeds of the point: they are merged) and an
  error naming both where they share a seed. `SOURCE#RUN,RUN` reads only those runs of
  SOURCE: e.g. the baseline of a committed curves.csv whose other run has been trained
  again."""
  runs: dict[str, list[dict]] = {}
  folders: dict[str, list[pathlib.Path]] = {}
  origin: dict[str, str] = {}
  for source in sources:
    path_text, _, selection = source.partition(RUN_SELECTOR)
    path = pathlib.Path(path_text)
    if path.is_dir():
      found = {name: (read_metrics(run), run) for name, run in find_runs(path).items()}
    elif path.is_file() and path.suffix == ".csv":
      found = {name: (records, None) for name, records in read_curves_csv(path).items()}
    else:
      raise FileNotFoundError(f"{path}: allowed: a sweep or run folder, or a curves.csv "
                              f"(optionally followed by {RUN_SELECTOR}RUN,RUN)")
    if selection:
      wanted = selection.split(",")
      unknown = [name for name in wanted if name not in found]
      if unknown:
        raise ValueError(f"{source}: no run {unknown} in {path}; allowed: {sorted(found)}")
      found = {name: found[name] for name in wanted}
    for name, (records, folder) in found.items():
      new = [folder] if folder is not None else []
      if name not in runs:
        runs[name], folders[name], origin[name] = records, new, source
        continue
      shared = _seeds(runs[name]) & _seeds(records)
      if shared:
        raise ValueError(f"run {name!r} is in both {origin[name]} and {source}, both with "
                         f"seeds {sorted(shared)}; allowed: each run name in one source "
                         f"(SOURCE{RUN_SELECTOR}RUN,RUN reads only the runs named), or "
                         "other seeds of the same point (a run with seed_offset)")
      if folders[name] and new:
        _check_same_point(name, folders[name][0], folder)
      runs[name], folders[name] = runs[name] + records, folders[name] + new
      origin[name] += f" and {source}"
  return runs, folders


def _seeds(records: Sequence[dict]) -> set[int]:
  return {int(r.get("seed", 0)) for r in records}


def _check_same_point(name: str, first: pathlib.Path, other: pathlib.Path) -> None:
  """Runs merged as one (other seeds of a point) must train the same: their config.json
  may differ in the seed keys only, and in what `run_differences` leaves out."""
  configs = []
  for folder in (first, other):
    path = folder / CONFIG_FILE
    if not path.exists():
      return
    configs.append(ml_collections.ConfigDict(json.loads(path.read_text())))
  for key, (a, b) in run_differences(*configs).items():
    if key not in SEED_KEYS:
      raise ValueError(f"run {name!r}: {first} and {other} hold other seeds of it but "
                       f"differ in config key {key!r} ({a!r} against {b!r}); allowed: "
                       f"runs of one point, which differ in {', '.join(SEED_KEYS)} only")


def config_differences(folders: dict[str, pathlib.Path | None]) -> dict[str, dict[str, Any]]:
  """Config keys whose values differ between the runs' config.json beyond what the run
  names say (a sweep names a point `key=value__key=value`), by key, with each run's value:
  e.g. one point that fell back to MJX-JAX among points on MuJoCo Warp. Runs without a
  config.json (read from a CSV), bookkeeping keys (logging, checkpoints, iteration
  counts: the summary compares over shared env steps) and keys that a run's config lacks
  (added since it ran, so it trained what their default trains) are left out."""
  flat: dict[str, dict[str, Any]] = {}
  for name, folder in folders.items():
    path = folder / CONFIG_FILE if folder is not None else None
    if path is not None and path.exists():
      try:
        flat[name] = flat_dict(json.loads(path.read_text()))
      except (json.JSONDecodeError, AttributeError) as e:
        raise ValueError(f"{path}: not a config written by pvp_jax.train ({e})") from None
  named = set().union(*(overridden_keys(name) for name in flat))
  keys = sorted(set.intersection(*(set(config) for config in flat.values())) - named
                if flat else ())
  return {k: {name: config[k] for name, config in flat.items()}
          for k in keys if not is_bookkeeping(k)
          and len({json.dumps(config[k]) for config in flat.values()}) > 1}


def _env_steps(record: dict) -> float:
  """A record's env steps (per seed); its iteration for metrics logged without them."""
  return record.get(X_KEY, record["iteration"])


def curves(records: Sequence[dict], metric: str) -> tuple[np.ndarray, np.ndarray]:
  """(x [T], y [S, T]) of `metric` over env steps, seeds stacked; iterations where every
  seed has a finite value are kept (episode metrics are NaN until an episode ends), so T
  may be 0."""
  by_seed: dict[int, dict[int, tuple[float, float]]] = {}
  for r in records:
    if metric in r:
      points = by_seed.setdefault(int(r.get("seed", 0)), {})
      if np.isfinite(r[metric]):
        points[int(r["iteration"])] = (float(_env_steps(r)), float(r[metric]))
  if not by_seed:
    raise KeyError(f"metric {metric!r} not found; available: "
                   f"{sorted({k for r in records for k in r})}")
  common = sorted(set.intersection(*(set(d) for d in by_seed.values())))
  x = np.array([by_seed[min(by_seed)][i][0] for i in common])
  y = np.array([[d[i][1] for i in common] for _, d in sorted(by_seed.items())])
  return x, y


def summarize(x: np.ndarray, y: np.ndarray, threshold: float | None,
              until: float = np.inf) -> dict[str, float]:
  """Final value (mean over the last 10% of iterations), area under the curve per env
  step, and env steps until the seed-mean first reaches `threshold`, all over the points
  at most `until` env steps; NaN without points."""
  keep = x <= until
  x, y = x[keep], y[:, keep]
  if not len(x):
    nan = float("nan")
    out = {"final_mean": nan, "final_std": nan, "auc": nan, "num_seeds": int(y.shape[0]),
           "env_steps": nan}
    return out if threshold is None else {**out, "steps_to_threshold": nan}
  final = final_values(x, y)
  mean = y.mean(axis=0)
  span = float(x[-1] - x[0]) if len(x) > 1 else 1.0
  auc = float(np.trapezoid(mean, x) / span) if len(x) > 1 else float(mean[0])
  out = {"final_mean": float(final.mean()), "final_std": float(final.std()),
         "auc": auc, "num_seeds": int(y.shape[0]), "env_steps": float(x[-1])}
  if threshold is not None:
    out["steps_to_threshold"] = steps_to(x, y, threshold)
  return out


def _first_crossing(x: np.ndarray, means: np.ndarray, threshold: float) -> np.ndarray:
  """Env steps where each curve of `means` [..., T] first reaches `threshold`; inf where
  it never does."""
  reached = means >= threshold
  return np.where(reached.any(axis=-1), x[reached.argmax(axis=-1)], np.inf)


def steps_to(x: np.ndarray, y: np.ndarray, threshold: float) -> float:
  """Env steps until the seed mean first reaches `threshold`; NaN if it never does."""
  step = float(_first_crossing(x, y.mean(axis=0), threshold)) if y.shape[1] else np.inf
  return step if np.isfinite(step) else float("nan")


def steps_to_interval(x: np.ndarray, y: np.ndarray, threshold: float, resamples: int = 10000,
                      seed: int = 0) -> tuple[float, float]:
  """95% percentile bootstrap interval of `steps_to` (seeds resampled with replacement,
  their mean curve's first crossing of `threshold`); a resample whose mean curve never
  reaches it counts as infinitely late, so a high end of inf says some resamples never do."""
  if not y.shape[1]:
    return float("nan"), float("nan")
  rng = np.random.default_rng(seed)
  picks = rng.integers(0, len(y), (resamples, len(y)))
  counts = (picks[:, :, None] == np.arange(len(y))).sum(axis=1)  # [resamples, seeds]
  means = counts @ y / len(y)  # each resample's mean curve, [resamples, T]
  steps = _first_crossing(x, means, threshold)
  low, high = np.percentile(steps, [2.5, 97.5], method="inverted_cdf")  # inf stays inf
  return float(low), float(high)


def bootstrap_difference(run: np.ndarray, baseline: np.ndarray, resamples: int = 10000,
                         seed: int = 0) -> tuple[float, float, float]:
  """(mean(run) - mean(baseline), and its 95% percentile bootstrap interval) over the
  seeds' final values, seeds resampled with replacement within each run."""
  rng = np.random.default_rng(seed)
  run, baseline = np.asarray(run, float), np.asarray(baseline, float)
  draws = (rng.choice(run, (resamples, run.size)).mean(axis=1)
           - rng.choice(baseline, (resamples, baseline.size)).mean(axis=1))
  low, high = np.percentile(draws, [2.5, 97.5])
  return float(run.mean() - baseline.mean()), float(low), float(high)


def welch_difference(run: np.ndarray, baseline: np.ndarray) -> tuple[float, float, float]:
  """(low, high, p) of Welch's t-test of mean(run) - mean(baseline): its 95% interval and
  two-sided p-value, over the seeds' final values; NaN with fewer than 2 finite seeds a
  run. With 3 seeds the percentile bootstrap's interval is narrower than the seeds' real
  spread (a run has 10 distinct resamples); Welch's, with its few degrees of freedom, is
  wider, so a difference whose both intervals exclude 0 is the firmer finding."""
  from scipy import stats  # noqa: PLC0415 (only a comparison needs it)
  run, baseline = np.asarray(run, float), np.asarray(baseline, float)
  run, baseline = run[np.isfinite(run)], baseline[np.isfinite(baseline)]
  if min(run.size, baseline.size) < 2:
    return float("nan"), float("nan"), float("nan")
  test = stats.ttest_ind(run, baseline, equal_var=False)
  interval = test.confidence_interval(0.95)
  return float(interval.low), float(interval.high), float(test.pvalue)


def seeds_for_power(run: np.ndarray, baseline: np.ndarray, power: float = 0.8,
                    alpha: float = 0.05, most: int = 100) -> float:
  """Seeds a run at which a two-sided two-sample t-test at `alpha` detects the observed
  difference of the seed means with probability `power`, were the observed difference
  and the seeds' pooled spread (std, ddof 1) the true ones: a planning number for more
  seeds (`seed_offset`), not a test. inf beyond `most`; NaN with fewer than 2 finite
  seeds a run or no spread."""
  from scipy import stats  # noqa: PLC0415 (only a comparison needs it)
  run, baseline = np.asarray(run, float), np.asarray(baseline, float)
  run, baseline = run[np.isfinite(run)], baseline[np.isfinite(baseline)]
  if min(run.size, baseline.size) < 2:
    return float("nan")
  spread = np.sqrt((run.var(ddof=1) + baseline.var(ddof=1)) / 2)
  if not spread > 0:
    return float("nan")
  effect = abs(run.mean() - baseline.mean()) / spread
  for n in range(2, most + 1):
    df, shift = 2 * n - 2, effect * np.sqrt(n / 2)
    t = stats.t.ppf(1 - alpha / 2, df)
    if stats.nct.sf(t, df, shift) + stats.nct.cdf(-t, df, shift) >= power:
      return float(n)
  return float("inf")


def add_welch_q(rows: Sequence[dict], baseline: str) -> None:
  """Sets each row's `welch_q`: its Welch p-value adjusted (Benjamini-Hochberg) over the
  comparisons of `rows` with the baseline, the baseline's own row left out (NaN there and
  where p is NaN). A page of many comparisons expects some p < 0.05 by chance; q < 0.05
  bounds the expected share of such false findings among those called at 5%."""
  from scipy import stats  # noqa: PLC0415 (only a comparison needs it)
  tested = [r for r in rows if r["run"] != baseline and np.isfinite(r["welch_p"])]
  q = stats.false_discovery_control([r["welch_p"] for r in tested]) if tested else []
  for row in rows:
    row["welch_q"] = float("nan")
  for row, value in zip(tested, q):
    row["welch_q"] = float(value)


def verdict(low: float, high: float) -> str:
  if not (np.isfinite(low) and np.isfinite(high)):
    return "no data"
  if low > 0:
    return "higher"
  if high < 0:
    return "lower"
  return "within the seed spread"


def final_values(x: np.ndarray, y: np.ndarray, until: float = np.inf) -> np.ndarray:
  """Each seed's final value (its mean over the last 10% of iterations up to `until`), as
  `summarize` takes it."""
  y = y[:, x <= until]
  return y[:, -max(1, y.shape[1] // 10):].mean(axis=1) if y.shape[1] else np.full(len(y), np.nan)


def thinned_rows(name: str, records: Sequence[dict], metrics: Sequence[str],
                 points: int) -> list[dict]:
  """Rows (run, seed, iteration, env_steps, metrics to 6 significant digits) of `points`
  blocks per seed: the seed's logged iterations cut into `points` even blocks, each row the
  block's mean (NaN where the block has no finite value) at its last iteration and env
  steps. Means rather than every k-th iteration, so a final value read back from the rows
  averages the same iterations as one read from the whole run, and a budget's rows hold no
  iteration past it."""
  by_seed: dict[int, list[dict]] = {}
  for r in records:
    by_seed.setdefault(int(r.get("seed", 0)), []).append(r)
  rows = []
  for seed, seed_records in sorted(by_seed.items()):
    seed_records.sort(key=lambda r: r["iteration"])
    values = np.array([[r.get(m, np.nan) for m in metrics] for r in seed_records], float)
    ends = np.unique(np.linspace(0, len(seed_records), points + 1).round().astype(int))
    for start, end in zip(ends[:-1], ends[1:]):
      block, last = values[start:end], seed_records[end - 1]
      finite = np.isfinite(block)
      with np.errstate(invalid="ignore"):  # 0 / 0: NaN where the block has no finite value
        means = np.where(finite, block, 0.0).sum(axis=0) / finite.sum(axis=0)
      rows.append({"run": name, "seed": seed, "iteration": int(last["iteration"]),
                   X_KEY: _env_steps(last),
                   **{m: float(f"{v:.6g}") for m, v in zip(metrics, means)}})
  return rows


def read_until(runs: dict[str, list[dict]], env_steps: float) -> dict[str, list[dict]]:
  """Every run as if it had stopped at `env_steps`."""
  return {name: [r for r in records if _env_steps(r) <= env_steps]
          for name, records in runs.items()}


def summary_rows(runs: dict[str, list[dict]], metric: str, threshold: float | None,
                 baseline: str | None, columns: Sequence[str],
                 wall_clock_min: dict[str, float] | None = None) -> list[dict]:
  """One summary row per run: `metric`'s final value over the env steps all runs reached,
  its AUC and env steps to `threshold`, the wall clock (where given), the comparison with
  `baseline`'s final value, and the final seed mean of each of `columns`."""
  main_curves = {name: curves(records, metric) for name, records in runs.items()}
  shared_end = min((float(x[-1]) for x, _ in main_curves.values() if len(x)), default=np.inf)
  baseline_final = None
  if baseline is not None:
    baseline_final = final_values(*main_curves[baseline], until=shared_end)
  rows = []
  for name, records in runs.items():
    x, y = main_curves[name]
    row = {"run": name, **summarize(x, y, threshold, until=shared_end),
           "run_env_steps": float(x[-1]) if len(x) else float("nan")}
    if wall_clock_min is not None:
      row["wall_clock_min"] = wall_clock_min[name]
    if baseline_final is not None:
      final = final_values(x, y, shared_end)
      diff, low, high = bootstrap_difference(final, baseline_final)
      welch_low, welch_high, welch_p = welch_difference(final, baseline_final)
      target = float(baseline_final.mean())
      steps_low, steps_high = steps_to_interval(x, y, target)
      row.update(vs_baseline=diff, vs_baseline_low=low, vs_baseline_high=high,
                 verdict=verdict(low, high), welch_low=welch_low, welch_high=welch_high,
                 welch_p=welch_p, welch_verdict=verdict(welch_low, welch_high),
                 seeds_for_power=seeds_for_power(final, baseline_final),
                 steps_to_baseline_final=steps_to(x, y, target),
                 steps_to_baseline_final_low=steps_low, steps_to_baseline_final_high=steps_high)
    for column in columns:
      try:
        row[column] = summarize(*curves(records, column), None, until=shared_end)["final_mean"]
      except KeyError:
        row[column] = float("nan")
    rows.append(row)
  if baseline is not None:
    add_welch_q(rows, baseline)
  return rows


def budget_tables(rows_by_budget: dict[float, list[dict]], metric: str,
                  baseline: str | None) -> str:
  """Markdown: `metric`'s final mean +- std per run (rows) at each budget (columns), and
  with a baseline each run's difference from it with the bootstrap interval and verdict,
  then with Welch's interval and verdict."""
  budgets = list(rows_by_budget)
  runs = [row["run"] for row in rows_by_budget[budgets[0]]]
  cell = {(b, row["run"]): row for b in budgets for row in rows_by_budget[b]}

  def table(names: Sequence[str], text: Callable[[dict], str]) -> str:
    lines = ["| run | " + " | ".join(f"{b:.4g}" for b in budgets) + " |",
             "|" + "---|" * (len(budgets) + 1)]
    lines += [f"| {run} | " + " | ".join(text(cell[b, run]) for b in budgets) + " |"
              for run in names]
    return "\n".join(lines) + "\n"

  reached = ", ".join(f"{rows_by_budget[b][0]['env_steps']:.4g}" for b in budgets)
  out = (f"`{metric}`, final value (mean +- std over seeds) at each env-step budget; each "
         f"column compares the runs over the env steps all of them reached: {reached}\n\n"
         + table(runs, lambda r: f"{r['final_mean']:.4g} +- {r['final_std']:.3g}"))
  if baseline is not None:
    out += (f"\nminus `{baseline}`, with the 95% bootstrap interval over seeds\n\n"
            + table([run for run in runs if run != baseline], lambda r: (
                f"{r['vs_baseline']:+.3g} [{r['vs_baseline_low']:+.3g}, "
                f"{r['vs_baseline_high']:+.3g}] {r['verdict']}"))
            + f"\nminus `{baseline}`, with Welch's t 95% interval, its p-value and q, the "
            "p-value adjusted (Benjamini-Hochberg) over this table's comparisons\n\n"
            + table([run for run in runs if run != baseline], lambda r: (
                f"{r['vs_baseline']:+.3g} [{r['welch_low']:+.3g}, "
                f"{r['welch_high']:+.3g}] {r['welch_verdict']} (p {r['welch_p']:.2g}, "
                f"q {r['welch_q']:.2g})")))
  return out


def plot_metric(runs: dict[str, list[dict]], metric: str, path: pathlib.Path) -> None:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
  for name, records in runs.items():
    try:
      x, y = curves(records, metric)
    except KeyError:
      continue
    mean, std = y.mean(axis=0), y.std(axis=0)
    ax.plot(x, mean, label=f"{name} (n={y.shape[0]})", linewidth=1.5)
    ax.fill_between(x, mean - std, mean + std, alpha=0.25)
  ax.set_xlabel("environment steps")
  ax.set_ylabel(metric)
  ax.grid(alpha=0.3)
  ax.legend(fontsize=7)
  fig.tight_layout()
  fig.savefig(path)
  plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("sources", nargs="+", metavar="SOURCE",
                      help="a sweep or run folder, or a curves.csv of an earlier plot; "
                      f"SOURCE{RUN_SELECTOR}RUN,RUN reads only those runs of it")
  parser.add_argument("--metric", default=DEFAULT_METRIC)
  parser.add_argument("--terms", action="store_true",
                      help="also plot every reward term and KPI")
  parser.add_argument("--threshold", type=float, default=None,
                      help="report env steps until the mean curve reaches this value")
  parser.add_argument("--baseline", default=None, metavar="RUN",
                      help="compare every run's final value with this run's (e.g. "
                      "srl.method=none): difference, bootstrap interval, verdict, and env "
                      "steps to reach the baseline's final value")
  parser.add_argument("--column", action="append", default=[], metavar="METRIC",
                      help="also give this metric's final value in the summary (e.g. "
                      "env/reward/action_smoothness); KPIs are always given")
  parser.add_argument("--points", type=int, default=200,
                      help="blocks of iterations per seed in curves.csv, each row a block mean "
                      "(default 200)")
  parser.add_argument("--until", type=float, default=None, metavar="N",
                      help="read every run as if it had stopped at N env steps (e.g. to "
                      "compare at a budget, or before a resume that reset the envs)")
  parser.add_argument("--budgets", type=_budgets, default=None, metavar="N,N",
                      help="also compare the runs at each of these env-step budgets (as "
                      "--until would, one at a time): budgets.md and budgets.csv")
  parser.add_argument("--seeds", type=_seeds_flag, default=None, metavar="K,K",
                      help="read only these seeds of every run (indices among a point's "
                      "seeds, e.g. 0,1,2)")
  parser.add_argument("--out", type=pathlib.Path, default=None,
                      help="output folder (default: the first SOURCE's folder/plots)")
  args = parser.parse_args(argv)
  if args.until is not None and not args.until > 0:
    _usage_error(f"--until {args.until:g}: allowed: a number of env steps > 0")
  try:
    runs, paths = read_sources(args.sources)
    differences = config_differences({name: folders[0] if folders else None
                                      for name, folders in paths.items()})
  except (FileNotFoundError, ValueError) as e:
    _usage_error(str(e))
  if args.seeds is not None:
    held = {name: _seeds(records) for name, records in runs.items()}
    lacking = {name: sorted(set(args.seeds) - seeds) for name, seeds in held.items()
               if not set(args.seeds) <= seeds}
    if lacking:
      _usage_error(f"--seeds {','.join(map(str, args.seeds))}: some runs lack some of these "
                   f"seeds ({lacking}); allowed: seeds that every run holds, "
                   f"{sorted(set.intersection(*held.values()))}")
    runs = {name: [r for r in records if int(r.get("seed", 0)) in args.seeds]
            for name, records in runs.items()}
  # a budget before a run's first logged iteration would leave that run without records
  start = max(min((_env_steps(r) for r in records), default=0.0)
              for records in runs.values())
  for flag, budget in ([("--until", args.until)] if args.until is not None else []) + [
      ("--budgets", b) for b in args.budgets or ()]:
    if budget < start:
      _usage_error(f"{flag} {budget:g}: before the first logged iteration of some runs "
                   f"({start:g} env steps); allowed: a number of env steps >= {start:g}")
  if args.until is not None:
    runs = read_until(runs, args.until)
  shared = set.intersection(*({k for r in records for k in r} for records in runs.values()))
  for flag, metric in [("--metric", args.metric)] + [("--column", c) for c in args.column]:
    if metric not in shared:
      lacking = [name for name, records in runs.items() if not any(metric in r for r in records)]
      _usage_error(f"{flag} {metric!r} is not in the metrics of the runs {lacking}; "
                   f"allowed: one of {sorted(shared)}")
  if args.points < 2:
    _usage_error(f"--points {args.points}: allowed: an integer >= 2 (two blocks for a "
                 "curve at least)")
  if args.baseline is not None and args.baseline not in runs:
    _usage_error(f"--baseline {args.baseline!r} is not a run of "
                 f"{', '.join(map(str, args.sources))}; allowed: one of {sorted(runs)}")
  first = pathlib.Path(args.sources[0].partition(RUN_SELECTOR)[0])
  out = args.out or (first if first.is_dir() else first.parent) / "plots"
  out.mkdir(parents=True, exist_ok=True)

  metrics = [args.metric]
  if args.terms:
    keys = sorted({k for records in runs.values() for r in records for k in r})
    metrics += [k for k in keys
                if k.startswith((REWARD_PREFIX, KPI_PREFIX)) and k != args.metric]
  for metric in metrics:
    plot_metric(runs, metric, out / (metric.replace("/", "_") + ".png"))

  kpis = sorted({k for records in runs.values() for r in records for k in r
                 if k.startswith(KPI_PREFIX)})
  seconds = {name: sum(wall_clock_seconds(f) or 0.0 for f in folders) if folders else None
             for name, folders in paths.items()}
  rows = summary_rows(runs, args.metric, args.threshold, args.baseline, (*args.column, *kpis),
                      {name: s / 60 if s is not None else float("nan")
                       for name, s in seconds.items()})
  columns = list(dict.fromkeys(k for row in rows for k in row))
  with open(out / "summary.csv", "w", newline="") as f:
    writer = csv.DictWriter(f, fieldnames=columns)
    writer.writeheader()
    writer.writerows(rows)
  curve_metrics = list(dict.fromkeys((*metrics, *args.column, *kpis)))
  with open(out / "curves.csv", "w", newline="") as f:
    writer = csv.DictWriter(f, fieldnames=["run", "seed", "iteration", X_KEY, *curve_metrics])
    writer.writeheader()
    for name, records in runs.items():
      writer.writerows(thinned_rows(name, records, curve_metrics, args.points))
  lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
  for row in rows:
    lines.append("| " + " | ".join(
        f"{row.get(c, ''):.4g}" if isinstance(row.get(c), float) else str(row.get(c, ""))
        for c in columns) + " |")
  header = f"metric: `{args.metric}`"
  if args.baseline is not None:
    header += (f"; baseline: `{args.baseline}` (vs_baseline: difference of final seed means, "
               "95% bootstrap interval over seeds; welch_*: Welch's t-test, its 95% interval "
               "and p-value; welch_q: the p-value adjusted (Benjamini-Hochberg) over the "
               "runs' comparisons)")
  values_by_key = {key: ", ".join(f"{name}: {value!r}" for name, value in values.items())
                   for key, values in differences.items()}
  if values_by_key:
    header += "\n\nThe runs also differ in config keys their names do not give:\n" + "\n".join(
        f"- `{key}`: {values}" for key, values in values_by_key.items())
  (out / "summary.md").write_text(header + "\n\n" + "\n".join(lines) + "\n")
  print("\n".join(lines))
  if args.budgets:
    rows_by_budget = {b: summary_rows(read_until(runs, b), args.metric, args.threshold,
                                      args.baseline, (*args.column, *kpis))
                      for b in args.budgets}  # no wall clock: it is the whole run's
    if args.baseline is not None:  # q over the whole table: every budget's comparisons
      add_welch_q([row for rows in rows_by_budget.values() for row in rows], args.baseline)
    with open(out / "budgets.csv", "w", newline="") as f:
      writer = csv.DictWriter(f, fieldnames=["budget", *columns])
      writer.writeheader()
      writer.writerows({"budget": b, **row} for b, rows in rows_by_budget.items() for row in rows)
    tables = budget_tables(rows_by_budget, args.metric, args.baseline)
    (out / "budgets.md").write_text(tables)
    print(tables, end="")
  for key, values in values_by_key.items():
    print(f"note: the runs differ in {key}: {values}")
  print(f"plots, summary and curves written to {out}")
  return 0


def _budgets(text: str) -> list[float]:
  """`--budgets 2.5e7,5e7,1e8`: env-step counts > 0, sorted."""
  try:
    budgets = sorted({float(part) for part in text.split(",")})
  except ValueError:
    budgets = []
  if not budgets or not all(np.isfinite(b) and b > 0 for b in budgets):
    raise argparse.ArgumentTypeError(f"{text!r}: allowed: env-step counts > 0, comma-separated "
                                     "(e.g. 2.5e7,5e7,1e8)")
  return budgets


def _seeds_flag(text: str) -> list[int]:
  """`--seeds 0,1,2`: seed indices >= 0, sorted."""
  try:
    seeds = sorted({int(part) for part in text.split(",")})
  except ValueError:
    seeds = []
  if not seeds or min(seeds) < 0:
    raise argparse.ArgumentTypeError(f"{text!r}: allowed: seed indices >= 0, comma-separated "
                                     "(e.g. 0,1,2)")
  return seeds


def _usage_error(message: str) -> NoReturn:
  """Ends the CLI on a user input error: one line on stderr, no traceback."""
  print(f"{PROG}: error: {message}", file=sys.stderr)
  sys.exit(USAGE_ERROR_EXIT_CODE)


if __name__ == "__main__":
  sys.exit(main())
