#!/usr/bin/env bash
# Peak memory and outcome of the hostile inputs of docs/outputs.md#hostile-input:
# each case is made in a scratch folder, run under /usr/bin/time, and printed as
# a row: case | exit code | peak RSS (MB) | seconds | the first line of stderr.
#
#     tools/hostile-rss.sh [BINARY]     # default target/debug/svbrdf-inspector
#
# Needs python3 with numpy, h5py and scipy (to make the AxF and .mat cases).
set -uo pipefail
export RUST_BACKTRACE=0  # as a user runs it (a backtrace costs ~60 MB of symbols)
repo="$(cd "$(dirname "$0")/.." && pwd)"
bin="$(realpath "${1:-$repo/target/debug/svbrdf-inspector}")"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"

row() { # name, command...
    local name="$1"; shift
    /usr/bin/time -f "%M %e" -o time.txt timeout 300 "$@" >out.txt 2>err.txt
    local rc=$?
    read -r kb secs < <(tail -1 time.txt)
    local msg
    msg="$( (grep -m1 '^Error' err.txt || grep -v '^\s*$' err.txt | tail -1) | cut -c1-150)"
    printf '| %s | %s | %.1f | %s | %s |\n' "$name" "$rc" "$(echo "$kb / 1024" | bc -l)" "$secs" "$msg"
}

# Writes a constant 16-bit RGB (or 8-bit grey) PNG of W x H, streamed.
png() { python3 - "$@" <<'PY'
import sys, zlib, struct
out, w, h, kind = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
def chunk(t, d):
    return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xffffffff)
depth, colour, bpp = (16, 2, 6) if kind == "rgb16" else (8, 0, 1)
c = zlib.compressobj(9)
row = b"\0" + (b"\x40\x00" * (w * 3) if kind == "rgb16" else b"\xff" * w)
body = b"".join(c.compress(row) for _ in range(h)) + c.flush()
with open(out, "wb") as f:
    f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0))
            + chunk(b"IDAT", body) + chunk(b"IEND", b""))
PY
}

echo "| case | exit | peak RSS MB | s | message |"
echo "|---|---|---|---|---|"
"$bin" simulate --out capset --materials 1 --size 32 --capture sphere >/dev/null 2>&1
cap="$(dirname "$(find capset -name filenames.txt | head -1)")"
row "intact 32 px capture: fit" "$bin" fit --material "$cap" --out fit0
fresh() { rm -rf "$1"; cp -r "$cap" "$1"; rm -rf "$1/fits"; }

fresh c1; first="$(head -1 c1/filenames.txt)"; png "c1/$first" 20000 20000 rgb16
row "20000^2 16-bit PNG as the first image: fit" "$bin" fit --material c1 --out f1
fresh c2; png c2/mask.png 30000 30000 grey8
row "30000^2 mask.png: fit" "$bin" fit --material c2 --out f2
fresh c3; rm -f c3/mask.png; png c3/flat.png 4000 4000 rgb16
while read -r n; do cp c3/flat.png "c3/$n"; done <c3/filenames.txt; rm c3/flat.png
row "every image 4000^2 constant ($(du -sh c3 | cut -f1) on disk): fit" "$bin" fit --material c3 --out f3
fresh c4; rm c4/light_directions.txt; ln -s /dev/zero c4/light_directions.txt
row "light_directions.txt -> /dev/zero: fit" "$bin" fit --material c4 --out f4
fresh c5; python3 -c "
import sys; f=open('c5/light_directions.txt','w')
for i in range(7000000): f.write('0 0 1\n')"
row "200 MB light_directions.txt: fit" "$bin" fit --material c5 --out f5
fresh c6; rm "c6/$first"; mkfifo "c6/$first"
row "a FIFO as the first image: fit" "$bin" fit --material c6 --out f6
python3 "$repo/tests/fixtures/axf/make_bomb.py" bomb.axf 4000
row "AxF of 4000^2 constant maps ($(du -h bomb.axf | cut -f1)): convert" "$bin" convert bomb.axf out7
cp "$repo/tests/fixtures/axf/external_storage.axf" ext.axf
row "AxF with external storage: convert" "$bin" convert ext.axf out8
python3 -c "
import numpy as np, scipy.io
scipy.io.savemat('normals.mat', {'N': np.zeros((4000, 4000, 3))}, do_compression=True)"
row ".mat truth of 4000^2 normals ($(du -h normals.mat | cut -f1)): eval --normals" \
    "$bin" eval --normals normals.mat --capture "$cap" --fit fit0
row "simulate --size 100000" "$bin" simulate --out s9 --materials 1 --size 100000
"$bin" simulate --out small --materials 1 --size 16 --no-lls >/dev/null 2>&1
row "train on a 16 px set, --steps 1" "$bin" train --set small --out m.svbrdfnet --steps 1
row "train --patch 100000" "$bin" train --set small --out m2.svbrdfnet --patch 100000
row "train --lr NaN" "$bin" train --set small --out m3.svbrdfnet --lr NaN
row "fit --threads 100000" "$bin" fit --material "$cap" --out f10 --threads 100000
