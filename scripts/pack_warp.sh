#!/usr/bin/env bash
# Packs what the `warp_stage` and `warp` plans of bench_gpu.sh carry to the device (64 MiB
# a call at most): .whl_lite (the wheels of .whl without the peer's) with .warp_a, then
# .warp_b, and .whl_peer (Playground's wheels, for `peer_warp`). warp-lang is packed as an
# xz tarball of the package without its CPU kernel compiler (warp-clang.so; the GPU
# compiles kernels with NVRTC), tests and examples: 79 MB instead of the 149 MB wheel,
# split so that both calls fit. Run from the repository root
# after ../shared/device/make_wheels.sh; xz -9 takes about 5 minutes on 2 cores.
set -euo pipefail
version=${WARP_VERSION:-1.19.0}   # the one mujoco-mjx 4.1.0 pins
first_part=${FIRST_PART:-14270000}  # bytes with .warp_a: 64 MiB - .whl_lite - the tree
site=$(mktemp -d)
trap 'rm -rf "$site"' EXIT
python3 -m pip install -q --no-deps --target "$site" "warp-lang==$version"
tar cf - -C "$site" --exclude=warp/tests --exclude=warp/examples \
  --exclude=warp/bin/warp-clang.so --exclude=__pycache__ warp | xz -9 -T2 > "$site/warp.tar.xz"
rm -rf .whl_lite .whl_peer .warp_a .warp_b && mkdir -p .whl_lite .whl_peer .warp_a .warp_b
for f in .whl/*.whl; do  # lxml, which Playground needs, is on the device
  case $(basename "$f") in playground-*|mediapy-*) ln -f "$f" .whl_peer/ ;; lxml-*) ;;
    *) ln -f "$f" .whl_lite/ ;; esac
done
head -c "$first_part" "$site/warp.tar.xz" > .warp_a/part.00
tail -c +"$((first_part + 1))" "$site/warp.tar.xz" > .warp_b/part.01
du -sb .whl_lite .whl_peer .warp_a .warp_b
