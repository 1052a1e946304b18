#!/usr/bin/env bash
# Times graspgraph beside a peer from PyPI on the same inputs, alternating runs, and prints the
# medians with the machine and its load. Today: AprilTag detection against pupil-apriltags on
# the grey frames `graspgraph bench apriltags --export` writes.
#
#   scripts/compare-peers.sh [RUNS]          (default 5 alternating runs)
#
# The peers are installed into a virtual environment of their own
# (${XDG_CACHE_HOME:-~/.cache}/graspgraph/peers; GRASPGRAPH_PEERS_VENV overrides), once. graspgraph
# is the dev-profile binary `./dev test` and `./dev demo` build (GRASPGRAPH_BIN overrides); it is
# built with cargo when missing.
set -euo pipefail
cd "$(dirname "$0")/.."

runs="${1:-5}"
[[ "$runs" =~ ^[1-9][0-9]*$ ]] || { echo "compare-peers: RUNS must be a positive whole number (got '$runs')" >&2; exit 2; }
venv="${GRASPGRAPH_PEERS_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/graspgraph/peers}"
say() { echo "compare-peers: $*" >&2; }

if [ ! -x "$venv/bin/python" ]; then
    say "creating the peers' virtual environment in $venv"
    python3 -m venv "$venv"
fi
# pupil-apriltags 1.0.4 is published as a source package only; its .post11 has the wheels.
"$venv/bin/pip" install -q "pupil-apriltags==1.0.4.post11" "numpy<3" "pillow<12"

bin="${GRASPGRAPH_BIN:-${CARGO_TARGET_DIR:-target}/debug/graspgraph}"
if [ ! -x "$bin" ]; then
    say "building graspgraph (dev profile)"
    cargo build --bin graspgraph
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$bin" bench apriltags --export "$work/tags" --json >/dev/null
for run in $(seq "$runs"); do
    say "run $run of $runs"
    "$bin" bench apriltags --json >>"$work/ours.jsonl"
    "$venv/bin/python" scripts/peers/apriltags.py "$work/tags" >>"$work/peer.jsonl"
done

"$venv/bin/python" - "$work" <<'EOF'
import json, os, pathlib, platform, statistics, sys
work = pathlib.Path(sys.argv[1])
read = lambda name: [json.loads(l) for l in (work / name).read_text().splitlines()]
ours, peer = read("ours.jsonl"), read("peer.jsonl")
med = lambda rows, key: statistics.median(r[key] for r in rows)
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
print(f"machine: {os.cpu_count()} cores, {cpu}; load average {os.getloadavg()[0]:.2f} (1 min)")
print(f"AprilTags, tag36h11, {ours[0]['width']}x{ours[0]['height']}, one thread, median of {len(ours)} alternating runs:")
g, d, p = med(ours, "grey_ms"), med(ours, "detect_ms"), med(peer, "detect_ms")
print(f"  graspgraph: grey {g:.2f} ms + detect {d:.2f} ms = {g + d:.2f} ms; tags {ours[0]['tags_found']} of {ours[0]['tags_in_view']}")
print(f"  pupil-apriltags 1.0.4.post11 (grey given): detect {p:.2f} ms; tags {peer[0]['tags_found']}")
print(f"  ratio (peer / graspgraph): detection alone {p / d:.2f}x, with the grey conversion {p / (g + d):.2f}x")
EOF
