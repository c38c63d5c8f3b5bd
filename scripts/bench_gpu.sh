#!/usr/bin/env bash
# The GPU benchmark session of docs/benchmarks.md: Oli velocity (PPO and PPO+PvP) at 4096
# envs with the default physics, the same with 2 substeps (sim_dt 0.005), and G1 at 8192
# envs. Each step has its own time limit so that one slow compile does not lose the rest.
# Usage (on the GPU machine, repository root): OUT=results bash scripts/bench_gpu.sh
set -u
out=${OUT:-bench_results}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
bench() {  # name seconds args...
  local name=$1 limit=$2; shift 2
  echo "=== $name"
  timeout "$limit" python3 -m pvp_jax.bench --repeats 3 --iterations 1 --out "$out/$name.json" "$@" \
    2>&1 | grep -v -i 'warp\|jaxopt\|warnings.warn' | tee "$out/$name.log"
}
bench oli_4096 240 --config experiments/velocity.py --num-envs 4096 --methods none,pvp --skip env
bench oli_4096_dt005 110 --config experiments/velocity.py --num-envs 4096 --methods pvp \
  --skip physics,env,rollout --set env.overrides.sim_dt=0.005
bench g1_8192 120 --config experiments/g1_velocity.py --num-envs 8192 --methods pvp \
  --skip physics,env,rollout
nvidia-smi --query-gpu=name,memory.total --format=csv > "$out/gpu.csv" 2>/dev/null || true
