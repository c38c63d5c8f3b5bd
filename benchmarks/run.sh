#!/usr/bin/env bash
# The benchmark suite behind docs/performance.md, for any CUDA machine with pvp_jax
# installed (`pip install -e ".[cuda]"`; the peer also needs `pip install -e ".[peer]"`).
#
#   bash benchmarks/run.sh PLAN [RESULTS_DIR]      # default RESULTS_DIR: bench_results/
#
# Plans (each writes one JSON per step into RESULTS_DIR and logs to RESULTS_DIR/bench.log):
#   targets     Oli 4096 envs PPO and PPO+PvP, G1 8192 envs PPO and PPO+PvP (training rows)
#   mimic       Oli velocity against Oli mimic, 4096 envs, PPO+PvP training rows
#   scaling     Oli at 1024, 4096, 16384 envs: physics-only, rollout-only and training rows
#   methods     Oli 4096 envs, training rows of PPO and every SRL method
#   levers      Oli 4096 envs, physics-only: the default against one lever at a time
#   peer        MuJoCo Playground's G1 joystick + Brax PPO (benchmarks/peer_playground.py)
#   g1_vs_peer  G1 8192 envs PPO+PvP and PPO, then the peer, in one run on the same GPU
#
# Every row is the median of 3 timed calls after two warm-up calls, and training rows are
# re-timed in turn over 3 rounds (bench --rounds), so a row's place in the process does not
# favour it. The experiments run their defaults: MuJoCo Warp physics on one GPU.
# PHYSICS=jax times every plan on MJX-JAX instead, the peer included; PEER_ARGS adds flags
# of benchmarks/peer_playground.py.
set -euo pipefail
cd "$(dirname "$0")/.."
plan=${1:-}
results=${2:-bench_results}
case "$plan" in
  targets|mimic|scaling|methods|levers|peer|g1_vs_peer) ;;
  *) echo "benchmarks/run.sh: unknown plan '$plan'; allowed: targets, mimic, scaling, methods," \
          "levers, peer, g1_vs_peer" >&2
     exit 2 ;;
esac
mkdir -p "$results"
export PYTHONUNBUFFERED=1
OLI=experiments/velocity.py
OLI_MIMIC=experiments/mimic.py
G1=experiments/g1_velocity.py
P=env.overrides.physics
physics=()
[ -n "${PHYSICS:-}" ] && physics=(--set "$P.impl=$PHYSICS")
TRAINING_ONLY="--skip physics,env,rollout,update"

bench() {  # name args...: one `python -m pvp_jax.bench` process, its table into bench.log
  local name=$1; shift
  echo "=== $name ($(date -u +%FT%TZ), $(git rev-parse --short HEAD))" | tee -a "$results/bench.log"
  python -m pvp_jax.bench --repeats 3 --rounds 3 --out "$results/$name.json" "${physics[@]}" "$@" \
    2>&1 | tee -a "$results/bench.log"
}
peer() {
  echo "=== peer ($(date -u +%FT%TZ))" | tee -a "$results/bench.log"
  python benchmarks/peer_playground.py --num-envs 8192 --impl "${PHYSICS:-warp}" \
    --out "$results/peer.json" ${PEER_ARGS:-} 2>&1 | tee -a "$results/bench.log"
}

nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm,power.limit --format=csv \
  > "$results/gpu.csv" 2>/dev/null || echo "nvidia-smi not found: no GPU line in $results/gpu.csv"
case "$plan" in
  targets)
    bench oli_4096 --config $OLI --num-envs 4096 --methods none,pvp $TRAINING_ONLY
    bench g1_8192 --config $G1 --num-envs 8192 --methods none,pvp $TRAINING_ONLY ;;
  mimic)
    bench oli_velocity_4096 --config $OLI --num-envs 4096 --methods pvp $TRAINING_ONLY
    bench oli_mimic_4096 --config $OLI_MIMIC --num-envs 4096 --methods pvp $TRAINING_ONLY ;;
  scaling)
    bench oli_scaling --config $OLI --num-envs 1024,4096,16384 --methods none,pvp --skip env,update ;;
  methods)
    bench oli_methods --config $OLI --num-envs 4096 --methods none,pvp,vae,simsiam,spr $TRAINING_ONLY ;;
  levers)
    bench oli_levers --config $OLI --num-envs 4096 --methods= --skip env,rollout,update \
      --variant "default" \
      --variant "robot_files env.overrides.sim_dt=0.002 $P.iterations=10 $P.ls_iterations=20" \
      --variant "no_randomization env.overrides.domain_randomization.enabled=False" \
      --variant "no_self_collisions $P.self_collisions=False" \
      --variant "elliptic_cone $P.cone=elliptic" ;;
  peer)
    peer ;;
  g1_vs_peer)
    bench g1_8192 --config $G1 --num-envs 8192 --methods pvp,none $TRAINING_ONLY
    peer ;;
esac
