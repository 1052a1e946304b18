#!/usr/bin/env bash
# Times graspgraph beside peers from PyPI on the same inputs, alternating runs, and prints the
# medians with the machine and its load: AprilTag detection against pupil-apriltags on the grey
# frames `graspgraph bench apriltags --export` writes, and the fusion of whole views (table
# plane, voxels, outliers, clusters) against Open3D on the view clouds `graspgraph bench
# perception --export-ply` writes.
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
"$venv/bin/pip" install -q "pupil-apriltags==1.0.4.post11" "open3d-cpu==0.20.0" libusb-package \
    "numpy<3" "pillow<12"
# Open3D links libusb-1.0.so.0; the libusb-package wheel ships the library under another name.
mkdir -p "$venv/libs"
ln -sf "$("$venv/bin/python" -c 'import libusb_package, pathlib; print(pathlib.Path(libusb_package.__file__).parent / "libusb-1.0.so")')" \
    "$venv/libs/libusb-1.0.so.0"
export LD_LIBRARY_PATH="$venv/libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"

bin="${GRASPGRAPH_BIN:-${CARGO_TARGET_DIR:-target}/debug/graspgraph}"
if [ ! -x "$bin" ]; then
    say "building graspgraph (dev profile)"
    cargo build --bin graspgraph
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$bin" bench apriltags --export "$work/tags" --json >/dev/null
"$bin" bench perception --export-ply "$work/clouds" --json >/dev/null
for run in $(seq "$runs"); do
    say "run $run of $runs"
    "$bin" bench apriltags --json >>"$work/tags_ours.jsonl"
    "$venv/bin/python" scripts/peers/apriltags.py "$work/tags" >>"$work/tags_peer.jsonl"
    "$bin" bench perception --json >>"$work/scan_ours.jsonl"
    "$venv/bin/python" scripts/peers/scan.py "$work/clouds" 2>/dev/null >>"$work/scan_peer.jsonl"
done

"$venv/bin/python" - "$work" <<'EOF'
import json, os, pathlib, platform, statistics, sys
work = pathlib.Path(sys.argv[1])
read = lambda name: [json.loads(l) for l in (work / name).read_text().splitlines()]
med = lambda rows, get: statistics.median(get(r) for r in rows)
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
print(f"machine: {os.cpu_count()} cores, {cpu}; load average {os.getloadavg()[0]:.2f} (1 min)")

ours, peer = read("tags_ours.jsonl"), read("tags_peer.jsonl")
g, d, p = med(ours, lambda r: r["grey_ms"]), med(ours, lambda r: r["detect_ms"]), med(peer, lambda r: r["detect_ms"])
print(f"AprilTags, tag36h11, {ours[0]['width']}x{ours[0]['height']}, one thread, median of {len(ours)} alternating runs:")
print(f"  graspgraph: grey {g:.2f} ms + detect {d:.2f} ms = {g + d:.2f} ms; tags {ours[0]['tags_found']} of {ours[0]['tags_in_view']}")
print(f"  pupil-apriltags 1.0.4.post11 (grey given): detect {p:.2f} ms; tags {peer[0]['tags_found']}")
print(f"  ratio (peer / graspgraph): detection alone {p / d:.2f}x, with the grey conversion {p / (g + d):.2f}x")

ours, peer = read("scan_ours.jsonl"), read("scan_peer.jsonl")
o, p = med(ours, lambda r: r["whole_views_ms_per_view"]["median"]), med(peer, lambda r: r["ms_per_view"])
stages = {n: med(peer, lambda r: r["stages_ms"][n]) for n in peer[0]["stages_ms"]}
print(f"Fusing whole views ({ours[0]['views']} views of {ours[0]['points_per_view']} points), median of {len(ours)} alternating runs:")
print(f"  graspgraph: {o:.1f} ms per view on {ours[0]['threads']} threads; {ours[0]['whole_views_voxels']} voxels in {ours[0]['whole_views_clusters']} clusters")
print(f"  Open3D 0.20 (open3d-cpu): {p:.1f} ms per view ({', '.join(f'{n} {v:.1f}' for n, v in stages.items())}); {peer[0]['voxels']} voxels in {peer[0]['clusters']} clusters")
print(f"  ratio (peer / graspgraph): {p / o:.1f}x")
print(f"  graspgraph's scan (boxes only, with matching): {med(ours, lambda r: r['ms_per_view']['median']):.1f} ms per view; centroid error max {ours[0]['centroid_error_mm']['max']:.2f} mm")
EOF
