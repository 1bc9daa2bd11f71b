#!/bin/bash
# Fly the campaigns behind the README's results table, docs/paper.md's table and the robustness
# report of docs/calibration.md, on the current code, into OUT (default runs/docs-tables):
#   cargo build --release && tools/docs-tables.sh [OUT]
# Each campaign's summary is OUT/<name>.json (`aeroscrew campaign --json`); a finished one is not
# flown again. About 25 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${AEROSCREW:-target/release/aeroscrew}
O=${1:-runs/docs-tables}
mkdir -p "$O"
printf '[mission]\nalign_to_plate = false\n' > "$O/held-level.toml"
cat configs/paper.toml configs/ideal-world.toml > "$O/paper-ideal.toml"
run() {
    local n=$1
    shift
    [ -f "$O/$n.json" ] && return 0
    rm -rf "${O:?}/$n"
    "$B" campaign "$@" --json --threads 2 --out "$O/$n" > "$O/$n.json.tmp"
    mv "$O/$n.json.tmp" "$O/$n.json"
}
I=configs/ideal-world.toml
run a --flights 1000 --seed 1                                   # (a) the default
run a5 --flights 1000 --seed 5                                  # (a) on a held-out seed
run b --flights 1000 --seed 1 --config configs/paper.toml       # (b) the paper's star
run c --flights 200 --seed 1 --no-coupling                      # (c) (a) without coupling
run d --flights 200 --seed 2                                    # (d) other seeds
run e --flights 200 --seed 1 --scenario corner                  # (e) Fig. 10
run f --flights 1000 --seed 1 --config $I                       # (f) (a) in the ideal world
run bf --flights 1000 --seed 1 --config "$O/paper-ideal.toml"   # (b) in the ideal world
run cf --flights 200 --seed 1 --no-coupling --config $I         # (c) in the ideal world
run ef --flights 200 --seed 1 --scenario corner --config $I     # (e) in the ideal world
run ep --flights 200 --seed 1 --scenario corner --config configs/paper.toml  # the paper's method in the corner
run ana --flights 200 --seed 1 --config "$O/held-level.toml"    # (a) held level while screwing
run cna --flights 200 --seed 1 --no-coupling --config "$O/held-level.toml"  # (c) held level
rob() {
    local n=$1
    shift
    [ -f "$O/$n/robustness.json" ] && return 0
    "$B" robustness "$@" --threads 2 --out "$O/$n" > "$O/$n.txt.tmp"
    mv "$O/$n.txt.tmp" "$O/$n.txt"
}
rob robustness --randomize configs/randomize.toml --flights 1000 --seed 2001       # the report
rob robustness2002 --randomize configs/randomize.toml --flights 1000 --seed 2002   # held out
# Tight holes with twice the search time (docs/calibration.md).
printf '[randomize]\nwall.hole_clearance = { uniform = [0.0004, 0.0007] }\n' > "$O/tight.toml"
printf '[mission]\nsearch_time_limit_s = 240.0\n' > "$O/limit.toml"
rob tight240 --randomize "$O/tight.toml" --config "$O/limit.toml" --flights 1000 --seed 3002 --bins 3
# The clearance alone, 0.4-1 mm, 120 s (docs/search.md).
printf '[randomize]\nwall.hole_clearance = { uniform = [0.0004, 0.001] }\n' > "$O/clearance.toml"
rob clearance --randomize "$O/clearance.toml" --flights 600 --seed 4002 --bins 6
echo "summaries in $O"
