#!/usr/bin/env bash
# GPU benchmark sessions behind docs/benchmarks.md, one plan per device call (each call
# has a 10-minute limit). Every step has its own time limit so that one slow compile
# does not lose the rest; results (JSON + logs) go to $OUT.
#   OUT=results bash scripts/bench_gpu.sh levers     # Oli 4096: default vs fast, physics levers
#   OUT=results bash scripts/bench_gpu.sh fast_g1_peer  # Oli fast PPO(+PvP), G1 8192, the peer
#   OUT=results bash scripts/bench_gpu.sh methods    # Oli 4096 fast physics: every SRL method
set -u
out=${OUT:-bench_results}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
OLI=experiments/velocity.py
G1=experiments/g1_velocity.py
P=env.overrides.physics
FAST="env.overrides.sim_dt=0.005 $P.iterations=4 $P.ls_iterations=8"
bench() {  # name seconds args...
  local name=$1 limit=$2; shift 2
  echo "=== $name ($(date +%T))"
  timeout "$limit" python3 -m pvp_jax.bench --repeats 3 --iterations 1 --out "$out/$name.json" "$@" \
    2>&1 | grep -v -i 'warp\|jaxopt\|warnings.warn' | tee "$out/$name.log"
}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$out/gpu.csv" 2>/dev/null
case "${1:-levers}" in
  levers)
    bench oli_default_vs_fast 280 --config $OLI --num-envs ${N_OLI:-4096} --methods none --skip env \
      --variant "default" --variant "fast $FAST"
    bench oli_physics_levers 220 --config $OLI --num-envs ${N_OLI:-4096} --methods '' --skip env,rollout \
      --variant "it4 $P.iterations=4 $P.ls_iterations=8" \
      --variant "dt005 env.overrides.sim_dt=0.005" \
      --variant "fast_noself $FAST $P.self_collisions=False" \
      --variant "fast_sparse $FAST $P.jacobian=sparse" \
      --variant "fast_elliptic $FAST $P.cone=elliptic" \
      --variant "fast_it2 env.overrides.sim_dt=0.005 $P.iterations=2 $P.ls_iterations=4"
    bench oli_default_zero_actions 60 --config $OLI --num-envs ${N_OLI:-4096} --methods '' \
      --skip env,rollout --actions zero
    ;;
  fast_g1_peer)  # the targets in one call: Oli fast physics, G1, then the peer (its
    # physics-only numbers come first, its training number last)
    bench oli_fast 170 --config $OLI --num-envs ${N_OLI:-4096} --methods none,pvp \
      --skip env,rollout --variant "fast $FAST"
    bench g1_8192 130 --config $G1 --num-envs ${N_G1:-8192} --methods pvp --skip env,rollout \
      --variant "default"
    (cd "$out" && IMPL=jax STEPS=${PEER_STEPS:-3000000} BATCHES=8192 timeout 270 \
       python3 "$OLDPWD/.peer/peer_playground_g1.py" 2>&1 | grep -v -i 'warp\|warnings.warn' \
       | tee peer.log | tail -3)
    ;;
  methods)  # a PPO+PvP policy on the fast physics (for the 1 kHz check), then every method
    run=/tmp/oli_fast_pvp
    echo "=== train $run ($(date +%T))"
    timeout ${TRAIN_S:-200} python3 -m pvp_jax.train --config $OLI --workdir $run --no_progress \
      --config.srl.method=pvp --config.log.tensorboard=False --config.log.every=10 \
      --config.checkpoint.every=40 --config.checkpoint.keep=1 \
      $(for kv in $FAST; do echo "--config.$kv"; done) 2>&1 | grep -v -i 'warp\|warnings.warn' | tail -5
    mkdir -p "$out/oli_fast_pvp" && cp $run/*.json $run/metrics.jsonl $run/policy.msgpack "$out/oli_fast_pvp/"
    bench oli_fast_methods 340 --config $OLI --num-envs ${N_OLI:-4096} --methods none,pvp,simsiam,vae,spr \
      --skip env,rollout,physics --variant "fast $FAST"
    ;;
  *) echo "unknown plan $1 (levers | fast_g1_peer | methods)"; exit 2 ;;
esac
