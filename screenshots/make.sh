#!/usr/bin/env bash
# Makes the README's screenshots: the real inspector window under Xvfb, rendered
# by Mesa's lavapipe (Vulkan on the CPU), on the built-in demo set.
#
#   bash screenshots/make.sh            # all shots into screenshots/
#   WAIT=20 bash screenshots/make.sh    # slower machine: wait longer per shot
#   BIN=target/debug/svbrdf-inspector bash screenshots/make.sh region perceptual
#                                       # a built binary, only the shots named
#
# Needs: xvfb, imagemagick, mesa-vulkan-drivers (apt). The demo set is created
# on first run (SVBRDF_INSPECTOR_DATA picks where); set MATERIAL to show another
# material of it (index, default 0); SET=FOLDER shows another set instead of the
# demo.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${BIN:-}" ]; then
    cargo build --release
    BIN=target/release/svbrdf-inspector
fi
ONLY=" $* "
WAIT=${WAIT:-12}
MATERIAL=${MATERIAL:-0}
Xvfb :99 -screen 0 1600x900x24 >/dev/null 2>&1 &
XVFB=$!
trap 'kill $XVFB 2>/dev/null || true' EXIT
sleep 1
export DISPLAY=:99 WGPU_BACKEND=vulkan

shot() {
    local name=$1
    shift
    if [ "$ONLY" != "  " ] && [[ "$ONLY" != *" $name "* ]]; then
        return
    fi
    "$BIN" open --material "$MATERIAL" ${SET:+"$SET"} "$@" >/dev/null 2>&1 &
    local app=$!
    sleep "$WAIT"
    import -window root "/tmp/svbrdf-shot.png"
    convert "/tmp/svbrdf-shot.png" -crop 1280x800+0+0 +repage "screenshots/$name.png"
    kill "$app" 2>/dev/null || true
    wait "$app" 2>/dev/null || true
    echo "screenshots/$name.png"
}

shot compare-observation --observation 30
shot compare-free-light --free-light 40,150
shot error-view --tab errors --observation 30
shot probe --observation 30 --probe 64,64
shot maps --tab maps
shot test-set --tab set
shot region --observation 30 --region 40,40,48,48
shot perceptual --tab errors --perceptual flip --observation 30
# The README's uncertainty shot is of a shadowed weave with a clipped highlight:
#   simulate --geometry ridges --saturation 0.6 ..., fit both, then
#   SET=that-set BIN=... bash screenshots/make.sh uncertainty
# (only when named: it needs its own SET).
if [[ "$ONLY" == *" uncertainty "* ]]; then
    shot uncertainty --tab maps --map "sd ln sigma_y"
fi
# Figure 2 on a small and on a large set (the README's pair): simulate 3 (or
# 67) materials, `batch fit` both methods, then SET=that-set ... make.sh
# figure2-3 (or figure2-67). Only when named (they need their own SET).
for n in 3 67; do
    if [[ "$ONLY" == *" figure2-$n "* ]]; then
        shot "figure2-$n" --tab set
    fi
done
