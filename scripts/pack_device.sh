#!/usr/bin/env bash
# Packs the device bundle (git-ignored folders, one call carries 64 MiB at most, the tree
# included) from the wheels of ../shared/device/make_wheels.sh in .whl:
#   .dev_site/site.tar.xz  every package of .whl but the peer's, installed for Python 3.12
#                          (the device's) without MJX's test data: 29 MB against 51 MB
#                          of wheels, so any call has room left (e.g. for .jaxcache)
#   .dev_warp_a/, .dev_warp_b/  warp-lang as an xz tarball (without its CPU kernel
#                          compiler warp-clang.so, tests and examples: 79 MB against the
#                          149 MB wheel), split so that part a travels with .dev_site
#   .dev_peer/peer.tar.xz  Playground and mediapy (the peer's), installed the same way
#   .peer/peer_playground_g1.py  ../shared/device's peer script, reading NUM_EVALS and
#                          RUN_EVALS (Brax's num_evals, run_evals) from the environment
# So MuJoCo Warp and the peer need two calls on one warm machine: carry
# [".dev_site", ".dev_warp_a"], then [".dev_warp_b", ".dev_peer", ".peer"].
# scripts/device_site.sh unpacks whatever was carried into /tmp/site on the device.
# Run from the repository root; xz -9 takes about 7 minutes on 2 cores. make_wheels.sh
# stops at the first package not installed here (`pip show` fails under pipefail), so
# the peer's wheels come separately:
#   python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 \
#     --platform any -d .whl playground mediapy
set -euo pipefail
python=${PYTHON312:-python3.12}   # pip installs cp312 wheels only from a Python 3.12
if ! "$python" -V > /dev/null 2>&1 && command -v pyenv > /dev/null; then
  # pyenv's shim refuses a version that is installed but not selected
  python=$(ls -d "$(pyenv root)"/versions/3.12*/bin/python3.12 2>/dev/null | tail -1 || true)
fi
"${python:-false}" -V > /dev/null 2>&1 || { echo "no Python 3.12 found: set PYTHON312" >&2; exit 1; }
warp_version=${WARP_VERSION:-1.19.0}   # the one mujoco-mjx 4.1.0 pins
limit=$((64 * 1024 * 1024 - 300 * 1024))   # a call's carry, less a margin
tree=$(git ls-files -z | xargs -0 du -cb | tail -1 | cut -f1)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
install() {  # dir wheels...: pip's --target install of local wheels, as on the device
  local dir=$work/$1; shift
  "$python" -m pip install -q --no-index --no-deps --no-compile --target "$dir" "$@"
}
peer_script=../shared/device/peer_playground_g1.py
mkdir -p .peer
"$python" - "$peer_script" .peer/peer_playground_g1.py <<'EOF'
import sys
src = open(sys.argv[1]).read()
evals = "params.update(num_timesteps=STEPS, num_evals=3)"
if src.count(evals) != 1:
    sys.exit(f"{sys.argv[1]}: want one line '{evals}' to read NUM_EVALS and RUN_EVALS")
open(sys.argv[2], "w").write(src.replace(evals, (
    'params.update(num_timesteps=STEPS, num_evals=int(os.environ.get("NUM_EVALS", "3")),\n'
    '              run_evals=os.environ.get("RUN_EVALS", "1") != "0")')))
EOF
# make_wheels.sh adds to .whl and never removes: a wheel left from an earlier install
# (mujoco 4.2.0 beside mjx 4.1.0 on 2026-12-19) would ship a mix the tests never ran
python3 - .whl/*.whl <<'EOF'   # under set -e, a refusal stops the pack
import importlib.metadata as md, re, sys
seen, bad = {}, []
for path in sys.argv[1:]:
    name, version = path.rsplit("/", 1)[-1].split("-")[:2]
    key = re.sub(r"[-_.]+", "-", name).lower()
    if key in seen:
        bad.append(f"{key}: two wheels, {seen[key]} and {version}")
    seen[key] = version
    try:
        here = md.version(key)
    except md.PackageNotFoundError:
        continue  # the peer's packages are not installed here
    if here != version:
        bad.append(f"{key}: wheel {version}, installed here {here}")
if bad:
    sys.exit("stale wheels in .whl (delete them, rerun make_wheels.sh):\n  " + "\n  ".join(bad))
EOF
lite=() peer=()
for f in .whl/*.whl; do  # lxml, which Playground needs, is on the device
  case $(basename "$f") in playground-*|mediapy-*) peer+=("$f") ;; lxml-*) ;; *) lite+=("$f") ;; esac
done
[ ${#peer[@]} -eq 2 ] || { echo "want one playground and one mediapy wheel in .whl (see the top)" >&2; exit 1; }
install site "${lite[@]}"
install peer "${peer[@]}"
"$python" -m pip install -q --no-deps --no-compile --target "$work/warp" "warp-lang==$warp_version"
rm -rf "$work/site/mujoco/mjx/test_data" "$work/site/bin" "$work/peer/bin"
rm -rf .dev_site .dev_warp_a .dev_warp_b .dev_peer
mkdir -p .dev_site .dev_warp_a .dev_warp_b .dev_peer
tar cf - -C "$work/site" . | xz -9 -T2 > .dev_site/site.tar.xz
tar cf - -C "$work/peer" . | xz -9 -T2 > .dev_peer/peer.tar.xz
tar cf - -C "$work/warp" --exclude=warp/tests --exclude=warp/examples \
  --exclude=warp/bin/warp-clang.so --exclude=__pycache__ warp | xz -9 -T2 > "$work/warp.tar.xz"
first=$((limit - tree - $(stat -c %s .dev_site/site.tar.xz)))
head -c "$first" "$work/warp.tar.xz" > .dev_warp_a/part.00
tail -c +"$((first + 1))" "$work/warp.tar.xz" > .dev_warp_b/part.01
du -sb .dev_site .dev_warp_a .dev_warp_b .dev_peer
