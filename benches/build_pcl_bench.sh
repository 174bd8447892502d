#!/usr/bin/env bash
# Builds benches/pcl_stage_timing against Debian's PCL (1.13 on bookworm) (apt-get install libpcl-dev g++
# pkg-config). The bench runs it when the binary exists. Flags as Debian builds PCL itself
# (-O2, no -march=native); pass NATIVE=1 for -O3 -march=native.
set -euo pipefail
cd "$(dirname "$0")"
if ! pkg-config --exists pcl_common 2>/dev/null; then
    echo "PCL 1.13 not found (apt-get install libpcl-dev g++ pkg-config)" >&2
    exit 1
fi
OPT="-O2"
[ "${NATIVE:-0}" = 1 ] && OPT="-O3 -march=native"
PKGS="pcl_common pcl_io pcl_filters pcl_features pcl_segmentation pcl_sample_consensus pcl_search pcl_kdtree pcl_registration"
# shellcheck disable=SC2046
g++ -std=c++17 $OPT -DNDEBUG pcl_stage_timing.cpp -o pcl_stage_timing $(pkg-config --cflags --libs $PKGS)
echo "built $(pwd)/pcl_stage_timing"
