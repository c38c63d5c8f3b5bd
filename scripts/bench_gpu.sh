#!/usr/bin/env bash
# GPU benchmark sessions behind docs/benchmarks.md, one plan per device call (each call
# has a 10-minute limit). Every step has its own time limit so that one slow compile
# does not lose the rest; results (JSON + logs) go to $OUT.
#   OUT=results bash scripts/bench_gpu.sh levers   # Oli 4096: robot-file vs default physics, levers
#   OUT=results bash scripts/bench_gpu.sh targets  # Oli 4096 PPO(+PvP), G1 8192 PPO(+PvP)
#   OUT=results bash scripts/bench_gpu.sh scaling  # Oli at 1024, 4096, 16384 envs
#   OUT=results bash scripts/bench_gpu.sh peer     # Playground's G1 + Brax PPO, alone, PEER_S s
#   OUT=results bash scripts/bench_gpu.sh g1_vs_peer  # G1 8192 PPO+PvP / PPO, then the peer
#   OUT=results bash scripts/bench_gpu.sh learner  # Oli 4096: the learner alone per method, bf16, minibatches
#   OUT=results bash scripts/bench_gpu.sh methods  # Oli 4096: training per method
#   OUT=results bash scripts/bench_gpu.sh precision  # Oli 4096: physics TF32 vs f32, training per method f32 vs bf16
#   OUT=results bash scripts/bench_gpu.sh precision_learning  # Oli PvP (PL_METHOD) curves, f32 vs bf16, 4 seeds
#   OUT=results bash scripts/bench_gpu.sh proportion_learning  # Oli PvP curves on Warp, p = 1 vs PL_PROPORTION
#   OUT=results bash scripts/bench_gpu.sh proportion_costs  # Oli on Warp: PvP, SimSiam, VAE at PL_PROPORTION vs p = 1
#   OUT=results bash scripts/bench_gpu.sh srl_profile  # Oli 4096: PPO, VAE update-only traces at p = 1, PL_PROPORTION
#   OUT=results bash scripts/bench_gpu.sh hlo_dump  # Oli 4096: PPO, VAE update-only traces and optimised HLO
#   OUT=results bash scripts/bench_gpu.sh interval_learning  # Oli PvP curves on Warp, SRL every iteration vs every 50th
#   OUT=results bash scripts/bench_gpu.sh interval_costs  # Oli on Warp: PvP, SimSiam, VAE with the SRL term every 50th iteration
#   OUT=results BASE_TREE=.bench_base bash scripts/bench_gpu.sh learner_ab  # learner before/after
#     (EXTRA_TREE=.bench_flat adds a third tree's update-only rows); AB_METHODS (default none,pvp,spr)
#   OUT=results BASE_TREE=.bench_head bash scripts/bench_gpu.sh physics_ab  # physics before/after
#   OUT=results BASE_TREE=.bench_head bash scripts/bench_gpu.sh flags_ab  # Oli: physics
#     before/after, then XLA_LEVER (process-wide XLA flags) against the default
#   OUT=results bash scripts/bench_gpu.sh align_ab  # Oli: learner with / without padded GEMMs
#   OUT=results bash scripts/bench_gpu.sh spr_profile  # SPR: noise cost, update-only traces
#   OUT=results bash scripts/bench_gpu.sh g1_levers  # G1 8192 physics levers
#   OUT=results bash scripts/bench_gpu.sh g1_policy  # G1 PvP policy (G1_CAPS; RESUME=1 continues)
#   OUT=results bash scripts/bench_gpu.sh warp_stage  # G1 8192 MJX-JAX rows; carry .dev_site, .dev_warp_a
#   OUT=results bash scripts/bench_gpu.sh warp  # next call, same machine: G1 on MuJoCo Warp, the
#     peer on Warp; carry .dev_warp_b, .dev_peer, .peer
#   OUT=results bash scripts/bench_gpu.sh oli_warp  # Oli 4096 on Warp vs MJX-JAX (warp-lang unpacked)
#   OUT=results bash scripts/bench_gpu.sh oli_policy  # Oli PvP policy on Warp (RESUME=1 continues)
# Every call first runs `bash scripts/device_site.sh && export PYTHONPATH=/tmp/site:$PWD`
# with .dev_site carried (scripts/pack_device.sh builds the bundle).
# experiments/velocity.py runs the fast physics (dt 0.005, 4 / 8 iterations) by default.
#
# Update-only and training rows are re-timed in turn ROUNDS (default 3) times after all
# rows of a step ran (bench --rounds): on 2026-12-16 the same PvP row gave 307k first and
# 316k second in its process, while PPO agreed within 0.2%.
# A device call returns at most 8 files: each step writes its JSON, all steps log to
# $OUT/bench.log (the peer to $OUT/peer.log).
# Compiles take 25-90 s a row, most of a call. The persistent compilation cache
# (JAX_COMPILATION_CACHE_DIR, default /tmp/jaxcache) is seeded from .jaxcache/jaxcache.tgz.*
# when carried; with PACK_CACHE=1 it is packed into $OUT/jaxcache.tgz.00, .01 at the end
# (15 MiB parts: a returned file may have 16 MiB; more than 2 parts would not travel back
# with the wheels). Copy the parts into .jaxcache/ (git-ignored) and carry .jaxcache with
# the next call. Its entries hold per card kind, JAX version and program.
# MuJoCo Warp's kernels (47 modules for G1, 62-74 s to build on a fresh H100/H200) live in
# WARP_CACHE_PATH (default /tmp/warpcache), seeded the same way from
# .warpcache/warpcache.tgz.* and, with PACK_CACHE=1 (or PACK_CACHE=warp alone), returned
# as $OUT/warpcache.tgz.* (binaries and their .meta only: Warp loads those without
# building). Its entries hold per GPU architecture (sm_90: H100 and H200) and Warp version.
set -u
out=${OUT:-bench_results}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
OLI=experiments/velocity.py
G1=experiments/g1_velocity.py
P=env.overrides.physics
ROBOT="env.overrides.sim_dt=0.002 $P.iterations=10 $P.ls_iterations=20"  # the robot files'
PEER_CAPS="$P.iterations=3 $P.ls_iterations=5"  # Playground G1's solver caps
# $G1 and $OLI train on MuJoCo Warp on a GPU (physics.impl 'auto'), but warp-lang does not
# fit one call's carry beside .dev_site (warp_stage, then warp, unpack it over two calls):
# the one-call plans time them on MJX-JAX
ON_JAX="--set $P.impl=jax"
PHYSICS_ONLY="--methods= --skip env,rollout,update"  # bench rows: physics-only
warp_rows="--methods pvp --skip env,rollout,update"  # the warp plans' G1 rows
[ "${WARP_PHYSICS_ONLY:-0}" = 1 ] && warp_rows=$PHYSICS_ONLY
# Log noise dropped from the steps' output: Warp's banner and per-kernel load lines,
# deprecation warnings. (Not every line naming Warp: that dropped the rows of Warp variants.)
NOISE='^Module .* load on device|^Warp [0-9]|^ +/.*/warp/[0-9.]+$|^ +(CUDA Toolkit|Devices:|"cpu"|"cuda:|Kernel cache)|jaxopt|warnings.warn'
bench() {  # name seconds args...; runs the tree $TREE (default: this one)
  local name=$1 limit=$2 dest rounds="--rounds ${ROUNDS:-3}"; shift 2
  dest=$(realpath "$out")
  [ -n "${TREE:-}" ] && rounds=""  # an earlier tree's bench may not have --rounds
  echo "=== $name ($(date +%T))"
  (cd "${TREE:-.}" && timeout "$limit" python3 -m pvp_jax.bench --repeats 3 $rounds \
     --out "$dest/$name.json" "$@" 2>&1 | grep -v -E "$NOISE" \
     | tee -a "$dest/bench.log")
}
peer() {  # seconds. MuJoCo Playground's G1 + Brax PPO (PEER_IMPL: its physics backend,
  # default jax; Playground's own default is warp, whose kernels then printf at every solver
  # cap: filtered from the log). Brax's training/sps excludes its
  # evaluations, so they are skipped (RUN_EVALS=0: their compile took minutes); 5 epochs of
  # 1M steps: the first includes the training compile and the second was still slow on
  # 2026-12-16 (58k vs 98k), so the last three give the rate.
  echo "=== peer ($(date +%T))"
  (cd "$out" && IMPL=${PEER_IMPL:-jax} STEPS=${PEER_STEPS:-5000000} NUM_EVALS=6 RUN_EVALS=0 BATCHES=8192 \
     timeout "$1" python3 "$OLDPWD/.peer/peer_playground_g1.py" 2>&1 \
     | grep -v -E "$NOISE" | grep -v -i "please increase\|print warning" | tee peer.log | tail -3)
}
plan_left() {  # seconds left of PLAN_S (the call's limit less the install)
  echo $(( ${PLAN_S:-570} - SECONDS ))
}
peer_rest() {  # the peer in what is left of PLAN_S, if that is over a minute
  local left=$(plan_left)
  if [ "$left" -gt 60 ]; then peer "$left"; else echo "only ${left} s left: the peer skipped"; fi
}
train_run() {  # run_dir seconds args...: the training CLI with args into run_dir; with
  # RESUME=1 and an earlier run there (same warm machine) it continues that run instead
  local run=$1 limit=$2; shift 2
  echo "=== train $run ($(date +%T))"
  if [ "${RESUME:-0}" = 1 ] && [ -e "$run/config.json" ]; then set -- --resume "$run"
  else set -- --workdir "$run" "$@"; fi
  timeout "$limit" python3 -m pvp_jax.train --no_progress "$@" 2>&1 \
    | grep -v -E "$NOISE" | tail -5
}
learning_runs() {  # key values...: one training CLI run of PPO + SRL (PL_METHOD, default
  # pvp) on Oli velocity per value of config key `key`, PL_SEEDS (4) seeds vmapped of
  # N_SEED_ENVS (1024) envs each, physics PL_PHYSICS (KEY=VALUE, default MJX-JAX), TRAIN_S
  # s each, LEARNING_ARGS (--config.KEY=VALUE ...) on top; RESUME=1 continues them on the
  # same warm machine. Each run's per-seed metrics
  # and configs come back in $OUT/<method>_<value>/ (compare them with `python -m
  # pvp_jax.plot`).
  local key=$1 method=${PL_METHOD:-pvp} value run
  shift
  for value in "$@"; do
    run=/tmp/learning_${method}_$value
    train_run $run ${TRAIN_S:-270} --config $OLI --config.${PL_PHYSICS:-$P.impl=jax} \
      --config.srl.method=$method --config.num_seeds=${PL_SEEDS:-4} \
      --config.num_envs=${N_SEED_ENVS:-1024} --config.$key=$value --config.log.tensorboard=False \
      --config.checkpoint.every=50 --config.checkpoint.keep=1 ${LEARNING_ARGS:-}
    mkdir -p "$out/${method}_$value" && cp $run/*.json $run/metrics.jsonl "$out/${method}_$value/"
  done
}
policy_run() {  # name config n_envs n_seeds [KEY=VALUE ...]: TRAIN_S s of the training CLI
  # with PPO+PvP on config, the overrides and TRAIN_ARGS (--config.KEY=VALUE ...) on top
  # (the policy exported is seed 0's). Its policy, configs and metrics come back in
  # $OUT/name/, and the whole run folder as $OUT/name/run.tgz: its checkpoints hold the
  # learner only (checkpoint.env_state False; 8192 env states would be 0.7 GB).
  # RESUME=1 continues the run of an earlier call on the same warm machine, or, on a fresh
  # one, the run.tgz of an earlier call carried as .<robot>run/run.tgz (git-ignored, e.g.
  # `mkdir -p .g1run && cp RESULTS/g1_pvp/run.tgz .g1run/`, carry [".g1run"]).
  local name=$1 config=$2 n_envs=$3 n_seeds=$4
  local run=/tmp/$name carried=.${name%_pvp}run/run.tgz
  shift 4
  if [ "${RESUME:-0}" = 1 ] && [ ! -e $run/config.json ] && [ -e $carried ]; then
    tar xzf $carried -C /tmp && echo "unpacked the carried run into $run"
  fi
  train_run $run ${TRAIN_S:-540} --config $config --config.srl.method=pvp \
    --config.num_envs=$n_envs --config.num_seeds=$n_seeds \
    --config.log.tensorboard=False --config.log.every=10 \
    --config.checkpoint.every=20 --config.checkpoint.keep=1 --config.checkpoint.env_state=False \
    ${1:+$(printf -- '--config.%s ' "$@")} ${TRAIN_ARGS:-}
  mkdir -p "$out/$name" && cp $run/*.json $run/metrics.jsonl $run/policy.msgpack "$out/$name/"
  tar czf "$out/$name/run.tgz" -C /tmp $name && ls -la "$out/$name/run.tgz"
}
cache=${JAX_COMPILATION_CACHE_DIR:-/tmp/jaxcache}
warp_cache=${WARP_CACHE_PATH:-/tmp/warpcache}
export JAX_COMPILATION_CACHE_DIR=$cache WARP_CACHE_PATH=$warp_cache
mkdir -p "$cache" "$warp_cache"
seed_cache() {  # name dir: unpack the carried .name/name.tgz.* parts into dir, if any
  if ls ".$1/$1".tgz.* > /dev/null 2>&1; then
    cat ".$1/$1".tgz.* | tar xz -C "$2" && echo "$1 seeded"
  fi
}
seed_cache jaxcache "$cache"
seed_cache warpcache "$warp_cache"
split_parts() {  # name: stdin into $OUT/name.tgz.NN, 15 MiB parts, none over 2 parts
  split -b 15m -d - "$out/$1.tgz."
  if [ -e "$out/$1.tgz.02" ]; then echo "$1 over 30 MiB: not returned"; rm -f "$out/$1".tgz.*; fi
}
pack_cache() {  # PACK_CACHE=1: both caches, =jax or =warp: that one (a call returns 8 files)
  [ "$PACK_CACHE" = warp ] || tar cz -C "$cache" . | split_parts jaxcache
  if [ "$PACK_CACHE" != jax ] && [ -n "$(find "$warp_cache" -name '*.cubin' -o -name '*.ptx' | head -1)" ]; then
    (cd "$warp_cache" && find . \( -name '*.cubin' -o -name '*.ptx' -o -name '*.meta' \) -print0 \
      | tar cz --null -T -) | split_parts warpcache
  fi
}
PACK_CACHE=${PACK_CACHE:-0}
[ "$PACK_CACHE" != 0 ] && trap pack_cache EXIT
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$out/gpu.csv" 2>/dev/null
# the card's clock and power caps: two cards of one kind may differ in them (separate
# query: a field an older driver lacks fails the whole query)
nvidia-smi --query-gpu=clocks.max.sm,clocks.max.mem,power.limit,power.max_limit --format=csv >> "$out/gpu.csv" 2>/dev/null
case "${1:-levers}" in
  levers)
    bench oli_robot_vs_default 280 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods none --skip env,update \
      --variant "robot $ROBOT" --variant "default"
    bench oli_physics_levers 260 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods '' --skip rollout \
      --variant "default" --variant "it2 $P.iterations=2 $P.ls_iterations=4" \
      --variant "nodr env.overrides.domain_randomization.enabled=False" \
      --variant "noself $P.self_collisions=False" \
      --variant "elliptic $P.cone=elliptic"
    ;;
  targets)
    bench oli_4096 230 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods none,pvp --skip env,rollout,update
    bench g1_8192 300 --config $G1 $ON_JAX --num-envs ${N_G1:-8192} --methods none,pvp --skip env,rollout,update
    ;;
  scaling)  # the issue's env counts in one process: Oli physics-only, rollout-only and
    # training rows (PPO, PPO + PvP) with the peak memory at N_LIST envs
    bench oli_scaling ${SCALING_S:-560} --config $OLI $ON_JAX --num-envs ${N_LIST:-1024,4096,16384} \
      --methods none,pvp --skip env,update
    ;;
  peer)  # alone; its physics-only numbers come first, its training number last
    peer ${PEER_S:-560}
    ;;
  g1_vs_peer)  # the G1 target in one call: our training (PPO+PvP first), then the peer
    # with what is left of PLAN_S seconds (the device call's limit less the wheel install).
    # G1_LEVER ('NAME KEY=VALUE ...') adds a second variant of ours after the default;
    # G1_VARIANT ('NAME KEY=VALUE ...') replaces the default.
    bench g1_8192 ${G1_S:-250} --config $G1 $ON_JAX --num-envs ${N_G1:-8192} --methods ${G1_METHODS:-pvp,none} \
      --skip env,rollout,physics,update ${G1_LEVER:+--variant default --variant "$G1_LEVER"} \
      ${G1_VARIANT:+--variant "$G1_VARIANT"}
    peer_rest
    ;;
  learner)  # update-only rows (GAE + epochs on a synthetic rollout; no env program):
    # per method with a trace summary per row (where the SRL time goes), then float32
    # networks and twice the minibatches for PPO and PvP (time per minibatch step flat:
    # launch-bound; halved: throughput-bound). On 2026-12-13 (H200) a row took 41-52 s,
    # nearly all of it compile.
    bench oli_update 280 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods none,pvp,vae,spr \
      --skip env,rollout,physics,train --profile /tmp/traces
    bench oli_update_levers 260 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods none,pvp \
      --skip env,rollout,physics,train --variant "f32 network.compute_dtype=float32" \
      --variant "mb8 ppo.num_minibatches=8"
    ;;
  spr_profile)  # where SPR's learner time goes: the augmentation noise per PRNG and dtype
    # (scripts/bench_rng.py), then Oli update-only rows of PPO and PPO + SPR, bf16 then
    # float32 networks, with trace summaries (about 100 s a row on the H200 of 2026-12-20,
    # SPR's compile 85 s; float32's ran that day, so bf16 comes first)
    if [ "${SPR_RNG:-1}" = 1 ]; then  # SPR_RNG=0 skips the PRNG step (measured 2026-12-20)
      echo "=== rng ($(date +%T))"
      timeout 120 python3 scripts/bench_rng.py 2>&1 | grep -v -E "$NOISE" | tee "$out/rng.json" \
        | tee -a "$out/bench.log"
    fi
    bench spr_update ${SPR_S:-400} --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods none,spr \
      --skip env,rollout,physics,train --profile /tmp/traces \
      --variant "bf16" --variant "f32 network.compute_dtype=float32"
    ;;
  learner_ab)  # the learner before and after a change, in one call: update-only rows of
    # the tree BASE_TREE (an earlier commit's pvp_jax envs robots experiments, e.g. from
    # `git archive REV pvp_jax envs robots experiments | tar x -C .bench_base`), then of
    # this tree (with trace summaries); update-only rows predict the training cost
    TREE=${BASE_TREE:?set BASE_TREE} bench base_update 160 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} \
      --methods ${AB_METHODS:-none,pvp,spr} --skip env,rollout,physics,train
    bench oli_update 190 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods ${AB_METHODS:-none,pvp,spr} \
      --skip env,rollout,physics,train --profile /tmp/traces
    if [ -n "${EXTRA_TREE:-}" ]; then  # a third tree, e.g. this one with one change made or undone
      TREE=$EXTRA_TREE bench extra_update 110 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} \
        --methods none,pvp --skip env,rollout,physics,train
    fi
    ;;
  physics_ab)  # physics-only of the tree BASE_TREE and of this one (Oli 4096, G1 8192), then
    # this tree's Oli training rows: a change to the simulated model, measured in one call.
    # AB_ROBOTS='oli' drops the G1 pair (160 s) for a shorter call.
    for robot in ${AB_ROBOTS:-oli g1}; do
      case $robot in oli) set -- "$OLI $ON_JAX" ${N_OLI:-4096} ;; *) set -- "$G1 $ON_JAX" ${N_G1:-8192} ;; esac
      TREE=${BASE_TREE:?set BASE_TREE} bench base_physics_$robot 80 --config $1 --num-envs $2 \
        $PHYSICS_ONLY
      bench physics_$robot 80 --config $1 --num-envs $2 $PHYSICS_ONLY
    done
    bench oli_train 230 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods pvp,none \
      --skip env,rollout,physics,update
    ;;
  flags_ab)  # Oli 4096 in one call: physics-only of BASE_TREE and of this tree, this
    # tree's training rows, then the same with XLA_LEVER, one process per flag setting
    # (default: while loops and conditionals run as CUDA graphs instead of one host-driven
    # launch per kernel and per loop iteration).
    lever=${XLA_LEVER:---xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL}
    n=${N_OLI:-4096}
    TREE=${BASE_TREE:?set BASE_TREE} bench base_physics_oli 80 --config $OLI $ON_JAX --num-envs $n \
      $PHYSICS_ONLY
    bench physics_oli 80 --config $OLI $ON_JAX --num-envs $n $PHYSICS_ONLY
    XLA_FLAGS="${XLA_FLAGS:-} $lever" bench physics_oli_lever 80 --config $OLI $ON_JAX --num-envs $n \
      $PHYSICS_ONLY
    bench oli_train 200 --config $OLI $ON_JAX --num-envs $n --methods pvp,none \
      --skip env,rollout,physics,update
    XLA_FLAGS="${XLA_FLAGS:-} $lever" bench oli_train_lever 120 --config $OLI $ON_JAX --num-envs $n \
      --methods pvp --skip env,rollout,physics,update
    ;;
  g1_levers)  # G1 8192 physics-only, one process: the default caps, the peer's caps, then
    # levers on top of the peer's caps (floor pairs only; 2 / 4 iterations), same 10 substeps
    bench g1_physics_levers 300 --config $G1 $ON_JAX --num-envs ${N_G1:-8192} $PHYSICS_ONLY \
      --variant "default" --variant "peer_caps $PEER_CAPS" \
      --variant "peer_caps_noself $PEER_CAPS $P.self_collisions=False" \
      --variant "it2 $P.iterations=2 $P.ls_iterations=4"
    ;;
  align_ab)  # Oli 4096 in one process: update-only rows with plain matmuls, then with the
    # default network.matmul_align (zero-padded GEMM inputs), then training rows
    bench oli_update_align ${ALIGN_UPDATE_S:-240} --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} \
      --methods none,pvp --skip env,rollout,physics,train \
      --variant "align1 network.matmul_align=1" --variant "default"
    bench oli_train ${ALIGN_TRAIN_S:-200} --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods pvp,none \
      --skip env,rollout,physics,update
    ;;
  g1_policy)  # a G1 PPO+PvP policy for the 1 kHz check on the CPU (`python -m
    # pvp_jax.evaluate --physics both`) on $G1's recipe (MuJoCo Warp: carry .dev_warp_b
    # after a call that carried .dev_warp_a); G1_CAPS (KEY=VALUE ...) on top, G1_SEEDS
    # seeds vmapped, N_G1 envs each. See policy_run; a carried run is .g1run/run.tgz.
    policy_run g1_pvp $G1 ${N_G1:-8192} ${G1_SEEDS:-1} $P.impl=warp ${G1_CAPS:-}
    ;;
  oli_policy)  # an Oli PPO+PvP policy on MuJoCo Warp for the 1 kHz check, warp-lang
    # unpacked as for g1_policy (impl=warp, not 'auto': the config check names a missing
    # warp-lang); OLI_SEEDS seeds vmapped, N_OLI envs each; OLI_PHYSICS (KEY=VALUE ...)
    # replaces impl=warp. A carried run is .olirun/run.tgz.
    policy_run oli_pvp $OLI ${N_OLI:-4096} ${OLI_SEEDS:-1} ${OLI_PHYSICS:-$P.impl=warp}
    ;;
  precision)  # Oli 4096: physics-only with JAX's default matmul precision (TF32 on NVIDIA
    # GPUs) and with full float32 physics, then, in one process, training rows per SRL
    # method (PPO first) with float32 networks and with bfloat16 networks (the SRL layers
    # follow network.compute_dtype)
    bench oli_physics_precision 90 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} $PHYSICS_ONLY \
      --variant "default" --variant "physics_highest $P.matmul_precision=highest"
    bench oli_train_precision ${PRECISION_S:-450} --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} \
      --methods ${PRECISION_METHODS:-none,pvp,simsiam,vae} --skip env,rollout,physics,update \
      --variant "float32 network.compute_dtype=float32" --variant "bf16"
    ;;
  precision_learning)  # learning curves of float32 against bfloat16 networks, MJX-JAX,
    # 4 seeds of N_SEED_ENVS (1024) envs
    learning_runs network.compute_dtype float32 bfloat16
    ;;
  proportion_learning)  # learning curves at data proportion 1 against PL_PROPORTION (0.25),
    # on MuJoCo Warp (warp-lang unpacked, as for oli_warp), 2 seeds of 4096 envs, the SRL
    # term in every iteration (as the forty-seventh session's curves; $OLI's default is 50)
    PL_PHYSICS=${PL_PHYSICS:-$P.impl=warp} PL_SEEDS=${PL_SEEDS:-2} N_SEED_ENVS=${N_SEED_ENVS:-4096} \
      LEARNING_ARGS="--config.srl.interval=1 ${LEARNING_ARGS:-}" learning_runs srl.data_proportion 1.0 ${PL_PROPORTION:-0.25}
    ;;
  interval_learning)  # learning curves with the SRL term in every iteration against every
    # PL_INTERVAL-th (50, the paper's best), on MuJoCo Warp as proportion_learning
    PL_PHYSICS=${PL_PHYSICS:-$P.impl=warp} PL_SEEDS=${PL_SEEDS:-2} N_SEED_ENVS=${N_SEED_ENVS:-4096} \
      learning_runs srl.interval 1 ${PL_INTERVAL:-50}
    ;;
  proportion_costs)  # training rows on MuJoCo Warp (warp-lang unpacked, as for oli_warp) at
    # data proportion PL_PROPORTION (0.15) against p = 1, Oli 4096, OLI_WARP_METHODS
    # (default none,pvp,simsiam,vae), the SRL term in every iteration: the cost side of
    # proportion_learning
    bench oli_warp_proportion ${OLI_WARP_S:-560} --config $OLI --set $P.impl=warp --set srl.interval=1 \
      --num-envs ${N_OLI:-4096} --methods ${OLI_WARP_METHODS:-none,pvp,simsiam,vae} \
      --skip env,rollout,physics,update --variant "p${PL_PROPORTION:-0.15} srl.data_proportion=${PL_PROPORTION:-0.15}" --variant p1
    ;;
  srl_profile)  # where an SRL method's fixed cost goes (the part of its learner time that
    # does not shrink with the data proportion p): update-only rows with trace summaries of
    # PPO and PROFILE_METHOD (default vae) at p = 1, then PROFILE_METHOD at PL_PROPORTION
    # (0.15). Learner only, so MJX-JAX: it runs in the first call of a Warp plan
    bench srl_update_p1 ${SRL_S:-220} --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} \
      --methods none,${PROFILE_METHOD:-vae} --skip env,rollout,physics,train --profile /tmp/traces_p1
    bench srl_update_p ${SRL_S:-220} --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} \
      --methods ${PROFILE_METHOD:-vae} --skip env,rollout,physics,train --profile /tmp/traces_p \
      --set srl.data_proportion=${PL_PROPORTION:-0.15}
    ;;
  hlo_dump)  # which computations an SRL method's update fuses: update-only rows with trace
    # summaries of PPO and HLO_METHOD (default vae) at data proportion PL_PROPORTION (0.15),
    # XLA's optimised HLO dumped; the update programs' modules (bench's jit_learner_update,
    # whose fusions the traces name) come back as $OUT/hlo.tgz. Learner only, so MJX-JAX:
    # it runs in the first call of a Warp plan
    XLA_FLAGS="${XLA_FLAGS:-} --xla_dump_to=/tmp/hlo" bench hlo_update ${HLO_S:-200} --config $OLI \
      $ON_JAX --num-envs ${N_OLI:-4096} --methods none,${HLO_METHOD:-vae} \
      --skip env,rollout,physics,train --profile /tmp/traces_hlo \
      --set srl.data_proportion=${PL_PROPORTION:-0.15}
    (cd /tmp/hlo && ls ./*jit_learner_update*after_optimizations.txt \
      | tar czf "$(realpath "$out")/hlo.tgz" -T - && tar tzvf "$(realpath "$out")/hlo.tgz")
    ;;
  interval_costs)  # training rows on MuJoCo Warp (warp-lang unpacked, as for oli_warp) with
    # the SRL term on every INTERVAL-th iteration (srl.interval, default 50: the paper's
    # best), Oli 4096, OLI_WARP_METHODS (default none,pvp,simsiam,vae). A timed call runs
    # INTERVAL iterations (bench's default), so it holds exactly one SRL iteration: the rows
    # are the amortised cost
    bench oli_warp_interval ${OLI_WARP_S:-540} --config $OLI --set $P.impl=warp \
      --num-envs ${N_OLI:-4096} --methods ${OLI_WARP_METHODS:-none,pvp,simsiam,vae} \
      --skip env,rollout,physics,update --set srl.interval=${INTERVAL:-50}
    ;;
  warp_stage)  # first of two calls on one warm machine (idle machines go back after 30 s),
    # carrying .dev_site and .dev_warp_a (scripts/pack_device.sh): the G1 MJX-JAX rows, the
    # baseline of `warp`. warp-lang (79 MB packed) is over one call's carry; its part a
    # stays in the tree for the next call. WARP_PHYSICS_ONLY=1 (both calls) keeps only
    # the physics-only rows.
    bench g1_jax ${WARP_S:-280} --config $G1 --num-envs ${N_G1:-8192} $warp_rows --variant "jax $P.impl=jax"
    ;;
  warp)  # second call, same machine, carrying .dev_warp_b, .dev_peer and .peer: the G1 rows
    # on MuJoCo Warp (physics.impl=warp), then the peer on Warp (Playground's own default)
    # in what is left of PLAN_S, then Oli physics-only with both backends if 90 s are left.
    # WARP_BASELINE=1 adds the MJX-JAX rows after Warp's in the same process (when
    # warp_stage ran physics-only, to spare device time)
    python3 -c "import warp" 2>/dev/null || { echo "no warp-lang: carry .dev_warp_b after warp_stage"; exit 3; }
    bench g1_warp ${WARP_S:-250} --config $G1 --num-envs ${N_G1:-8192} $warp_rows \
      --variant "warp $P.impl=warp" ${WARP_BASELINE:+--variant "jax $P.impl=jax"}
    if python3 -c "import mujoco_playground" 2>/dev/null; then PEER_IMPL=warp peer_rest
    else echo "no Playground: the peer skipped"; fi
    left=$(plan_left)
    [ "${WARP_PHYSICS_ONLY:-0}" = 1 ] || [ "$left" -lt 90 ] || bench oli_physics_warp "$left" \
      --config $OLI --num-envs ${N_OLI:-4096} $PHYSICS_ONLY --variant "warp $P.impl=warp" --variant "jax $P.impl=jax"
    ;;
  oli_warp)  # Oli 4096 on MuJoCo Warp against MJX-JAX in one process, on a machine that
    # unpacked warp-lang (carry .dev_warp_b, and .warpcache, after a call that carried
    # .dev_site and .dev_warp_a): physics-only, then training rows PPO and PPO + PvP
    bench oli_warp ${OLI_WARP_S:-500} --config $OLI --num-envs ${N_OLI:-4096} --methods ${OLI_WARP_METHODS:-none,pvp} \
      --skip env,rollout,update --variant "warp $P.impl=warp" --variant "jax $P.impl=jax"
    ;;
  methods)  # training per method (75-90 s compile a row on 2026-12-13)
    bench oli_train_methods 550 --config $OLI $ON_JAX --num-envs ${N_OLI:-4096} --methods none,pvp,vae,simsiam,spr \
      --skip env,rollout,physics,update
    ;;
  *) echo "unknown plan $1 (levers | targets | scaling | peer | g1_vs_peer | learner | learner_ab |"\
       "physics_ab | flags_ab | align_ab | spr_profile | g1_levers | g1_policy | methods | precision |"\
       "precision_learning | proportion_learning | proportion_costs | srl_profile | hlo_dump |"\
       "interval_costs | interval_learning | warp_stage | warp | oli_warp | oli_policy)"; exit 2 ;;
esac
