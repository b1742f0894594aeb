#!/usr/bin/env bash
# Kills `simulate` and `batch fit` at every call of a file-system syscall in
# turn (strace's fault injection: the K-th rename, mkdir or unlink gets
# SIGKILL), reruns the same command, and checks what is left: the rerun
# succeeds, every material and fit is complete, and no temporary, parked
# folder or lock of ours remains.
#
#     tools/kill-points.sh [BINARY]    # default target/debug/svbrdf-inspector
#
# Prints one line per syscall: how many kill points, how many left the folder
# clean after the rerun.
set -uo pipefail
export RUST_BACKTRACE=0  # as a user runs it (a backtrace costs ~60 MB of symbols)
repo="$(cd "$(dirname "$0")/.." && pwd)"
bin="$(realpath "${1:-$repo/target/debug/svbrdf-inspector}")"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"

leftovers() { find "$1" -name '.*' -o -name '*.lock' -o -name '*tmp*' -o -name '*.parked*' | head -5; }

check_set() { # folder: two complete materials, nothing of ours left
    [ "$(find "$1" -maxdepth 1 -name 'mat*' -type d | wc -l)" = 2 ] || { echo "materials: $(ls -a "$1")"; return 1; }
    for m in "$1"/mat*; do [ -f "$m/fits/ground-truth/fit.json" ] || { echo "$m: no truth"; return 1; }; done
    local l; l="$(leftovers "$1")"; [ -z "$l" ] || { echo "left: $l"; return 1; }
}

check_fits() {
    for m in "$1"/mat*; do [ -f "$m/fits/reference/fit.json" ] || { echo "$m: no reference fit"; return 1; }; done
    local l; l="$(leftovers "$1")"; [ -z "$l" ] || { echo "left: $l"; return 1; }
}

args_of() { # the arguments of command $1 on the folder S
    case "$1" in
        simulate) echo simulate --out S --materials 2 --size 16 --no-lls --seed 3 ;;
        batch) echo batch fit --set S ;;
    esac
}
simulate() { "$bin" $(args_of simulate); }
batch() { "$bin" $(args_of batch); }

run() { # what, syscall, make-fresh, command, check
    local what="$1" call="$2" fresh="$3" cmd="$4" check="$5" k=1 clean=0 bad=0
    while :; do
        rm -rf S; $fresh S
        # The binary itself under strace (its loader's opens count too).
        { strace -f -qq -o /dev/null -e trace="$call" -e inject="$call":signal=SIGKILL:when="$k" \
            "$bin" $(args_of "$cmd") >/dev/null 2>&1; } 2>/dev/null
        local rc=$?
        if [ "$rc" -ne 137 ] && [ "$rc" -ne 9 ] && ! [ "$rc" -gt 128 ]; then break; fi
        if $cmd S >/dev/null 2>err.txt && msg="$($check S)"; then
            clean=$((clean + 1))
        else
            bad=$((bad + 1)); echo "  $what $call kill $k: rerun failed: $msg $(head -2 err.txt)"
        fi
        k=$((k + 1))
        [ "$k" -gt 400 ] && break
    done
    echo "| $what | $call | $((k - 1)) | $clean | $bad |"
}

nothing() { :; }
"$bin" simulate --out base --materials 2 --size 16 --no-lls --seed 3 >/dev/null 2>&1
copy_base() { cp -r base "$1"; }
echo "| command | syscall | kill points | clean after rerun | failed |"
echo "|---|---|---|---|---|"
for call in rename mkdir fsync unlink openat; do
    run simulate "$call" nothing simulate check_set
done
for call in rename mkdir fsync unlink openat; do
    run "batch fit" "$call" copy_base batch check_fits
done
