#!/usr/bin/env bash
# The per-family prediction table of docs/fitting.md#held-out-observations:
# 9 simulated materials of each truth (Ward, GGX, sheen), 48^2, seed 11, with
# and without clipped highlights (--saturation 0.6); both fits holding out
# every 8th image; eval's median over materials of MAD (MEAS vs fit, in
# units of the largest diffuse albedo) in-sample, held-out and under the LLS
# (never fitted), with the LLS noise floor (MEAS vs GT).
#
#     tools/family-table.sh [BINARY] [SCRATCH]
set -euo pipefail
export RUST_BACKTRACE=0
repo="$(cd "$(dirname "$0")/.." && pwd)"
bin="$(realpath "${1:-$repo/target/debug/svbrdf-inspector}")"
work="${2:-$(mktemp -d)}"
mkdir -p "$work"
cd "$work"
echo "| truth | clipping | REF in / held / LLS | OURS in / held / LLS | LLS floor | held/in REF, OURS | worst held/in REF, OURS | worst LLS/floor REF, OURS |"
echo "|---|---|---|---|---|---|---|---|"
for brdf in ward ggx sheen; do
    for sat in none 0.6; do
        set_dir="$brdf-$sat"
        extra=()
        [ "$sat" = none ] || extra=(--saturation "$sat")
        [ -d "$set_dir" ] || "$bin" simulate --out "$set_dir" --materials 9 --size 48 --seed 11 --brdf "$brdf" "${extra[@]}" >/dev/null 2>&1
        "$bin" batch fit --set "$set_dir" --method reference --hold-out every:8 >/dev/null 2>&1
        "$bin" batch fit --set "$set_dir" --method learned --hold-out every:8 >/dev/null 2>&1
        "$bin" eval --set "$set_dir" --out "$set_dir.report.json" --force >/dev/null 2>&1
        python3 - "$set_dir.report.json" "$brdf" "$sat" "$set_dir" <<'PY'
import json, os, sys, statistics as st
r = json.load(open(sys.argv[1]))
def family(name):
    # The material's description file names its family ("simulated onyx (...)").
    try:
        first = open(os.path.join(sys.argv[4], name, name + ".txt")).readline()
        return first.split(":", 1)[1].split("(")[0].replace("simulated", "").strip()
    except (OSError, IndexError):
        return name
def med(f):
    v = [x for x in (f(m) for m in r["materials"]) if x is not None]
    return st.median(v) if v else float("nan")
def get(m, *path):
    for p in path:
        if not isinstance(m, dict) or p not in m:
            return None
        m = m[p]
    return m
row = {}
for role in ["reference", "learned"]:
    pair = f"measured_{role}"
    row[role] = [med(lambda m: get(m, "held_out", "mad_fitted", pair)),
                 med(lambda m: get(m, "held_out", "mad_held_out", pair)),
                 med(lambda m: get(m, "lls", "mad", pair))]
floor = med(lambda m: get(m, "lls", "mad", "measured_ground_truth"))
f = lambda v: " / ".join(f"{x:.4f}" for x in v)
# The medians hide the material that predicts worst: per fit, the largest
# ratio over the materials (and which material it is).
def worst(ratio):
    cells = []
    for role in ["reference", "learned"]:
        pairs = [(ratio(m, f"measured_{role}"), m["name"]) for m in r["materials"]]
        pairs = [(x, n) for x, n in pairs if x is not None]
        if not pairs:
            cells.append("-")
            continue
        x, n = max(pairs)
        cells.append(f"{x:.2f} ({family(n)})")
    return ", ".join(cells)
def held_in(m, pair):
    a, b = get(m, "held_out", "mad_fitted", pair), get(m, "held_out", "mad_held_out", pair)
    return b / a if a and b is not None else None
def lls_floor(m, pair):
    a, b = get(m, "lls", "mad", "measured_ground_truth"), get(m, "lls", "mad", pair)
    return b / a if a and b is not None else None
print(f"| {sys.argv[2]} | {sys.argv[3]} | {f(row['reference'])} | {f(row['learned'])} | {floor:.4f} | "
      f"{row['reference'][1]/row['reference'][0]:.3f}, {row['learned'][1]/row['learned'][0]:.3f} | "
      f"{worst(held_in)} | {worst(lls_floor)} |")
PY
    done
done
