#!/usr/bin/env bash
# The conversion error table of docs/export.md over a set (default: the demo
# set): for each material and fit, `export --format gltf` into a temporary
# folder and the MAD of the glTF re-render against the Ward fit, the closed
# form's, the same on the images the refinement did not use, the Ward fit's
# own MAD against the measurement and their ratio.
#   usage: tools/export-table.sh [SET] [FITS...]   (BIN=path/to/svbrdf-inspector)
set -euo pipefail
set_dir=${1:-${SVBRDF_INSPECTOR_DATA:-$HOME/.local/share/svbrdf-inspector}/demo-set-v2}
shift || true
fits=("$@")
[ ${#fits[@]} -gt 0 ] || fits=(reference learned)
bin=${BIN:-target/release/svbrdf-inspector}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "| material | family | fit | glTF vs Ward | closed form vs Ward | not refined on: refined / closed | Ward vs MEAS | glTF vs MEAS | conversion / fit |"
echo "|---|---|---|---|---|---|---|---|---|"
for m in "$set_dir"/mat*/; do
    name=$(basename "$m")
    family=$(grep -i -m1 '^family\|^name\|^material' "$m/$name.txt" 2>/dev/null | sed 's/^[^:=]*[:=] *//' || true)
    for f in "${fits[@]}"; do
        [ -e "$m/fits/$f" ] || continue
        out=$("$bin" export --format gltf "$m/fits/$f" "$tmp/$name-$f" 2>/dev/null)
        g() { echo "$out" | grep -m1 "$1" | awk '{print $NF}'; }
        unseen=$(echo "$out" | grep -m1 "did not use" | sed 's/.*refined \([0-9.]*\), closed form \([0-9.]*\).*/\1 \/ \2/')
        echo "| $name | $family | $f | $(g 'MAD glTF vs Ward fit') | $(g 'closed form vs Ward') | $unseen | $(g 'Ward fit vs measured') | $(g 'glTF vs measured') | $(g 'conversion / fit error') |"
    done
done
