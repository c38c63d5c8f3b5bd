#!/usr/bin/env bash
# On the device: unpacks into SITE (default /tmp/site) what this or an earlier call on the
# same warm machine carried of scripts/pack_device.sh's bundle. Each part is unpacked
# once; warp-lang once both its parts are there (part a stays in the tree between calls).
# Then: export PYTHONPATH=$SITE:$PWD.
set -euo pipefail
site=${SITE:-/tmp/site}
mkdir -p "$site"
unpack() { tar xJf "$1" -C "$site" && echo "unpacked $1"; }
if [ ! -d "$site/mujoco" ]; then
  [ -e .dev_site/site.tar.xz ] || { echo "no .dev_site carried, nothing in $site"; exit 3; }
  unpack .dev_site/site.tar.xz
fi
if [ ! -d "$site/warp" ] && ls .dev_warp_a/part.* .dev_warp_b/part.* > /dev/null 2>&1; then
  cat .dev_warp_a/part.* .dev_warp_b/part.* | tar xJ -C "$site" && echo "unpacked warp-lang"
fi
if [ ! -d "$site/mujoco_playground" ] && [ -e .dev_peer/peer.tar.xz ]; then
  unpack .dev_peer/peer.tar.xz
fi
