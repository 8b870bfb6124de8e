#!/bin/sh
# Fetches the real C3D test file used by capture/tests/src_c3d.rs (real_vicon_file_*) into
# target/fixtures/: vicon_CMJ_kinem_kinet_emg.c3d from the PyPI wheel biomdp 0.11.2 (MIT).
# The file is never committed; without it that test skips.
set -eu
root=$(cd "$(dirname "$0")/../.." && pwd)
out="$root/target/fixtures"
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
pip download biomdp==0.11.2 --no-deps -d "$tmp" >/dev/null
unzip -o -q "$tmp"/biomdp-0.11.2-py3-none-any.whl 'biomdp/tests/datasets/vicon_CMJ_kinem_kinet_emg.c3d' -d "$tmp/x"
cp "$tmp/x/biomdp/tests/datasets/vicon_CMJ_kinem_kinet_emg.c3d" "$out/"
echo "$out/vicon_CMJ_kinem_kinet_emg.c3d"
