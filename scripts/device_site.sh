#!/usr/bin/env bash
# On the device: unpacks into SITE (default /tmp/site) what this or an earlier call on the
# same warm machine carried of scripts/pack_device.sh's bundle. Each part is unpacked
# once; warp-lang once both its parts are there (part a stays in the tree between calls).
# Then: export PYTHONPATH=$SITE:$PWD.
set -euo pipefail
site=${SITE:-/tmp/site}
mkdir -p "$site"
unpack() {  # files...: one xz tarball, split into the files given; Python's lzma, since
  # the device may lack the xz tool
  cat "$@" | python3 -c "import sys, tarfile; tarfile.open(fileobj=sys.stdin.buffer, \
mode='r|xz').extractall(sys.argv[1], filter='fully_trusted')" "$site" && echo "unpacked $*"
}
if [ ! -d "$site/mujoco" ]; then
  [ -e .dev_site/site.tar.xz ] || { echo "no .dev_site carried, nothing in $site"; exit 3; }
  unpack .dev_site/site.tar.xz
fi
if [ ! -d "$site/warp" ] && ls .dev_warp_a/part.* .dev_warp_b/part.* > /dev/null 2>&1; then
  unpack .dev_warp_a/part.* .dev_warp_b/part.*
fi
if [ ! -d "$site/mujoco_playground" ] && [ -e .dev_peer/peer.tar.xz ]; then
  unpack .dev_peer/peer.tar.xz
fi
