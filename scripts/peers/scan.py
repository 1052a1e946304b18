"""Times Open3D on the view clouds `graspgraph bench perception --export-ply DIR` wrote.

The same job as graspgraph's fusion of whole views (the table plane, voxels above it, outliers
and clusters), with Open3D's own operations at graspgraph's settings: the table plane found by
RANSAC (5 mm) on a sample of every view, each view's cloud down-sampled to 5 mm voxels, the
views merged and down-sampled again, the voxels within 5 mm of the plane or more than 0.6 m
above it dropped, statistical outliers removed (20 neighbours, 2 standard deviations), clusters
by DBSCAN (1 cm, 3 points).
Loading the files is not timed. Prints one JSON object: ms_per_view (median of REPEATS),
stages_ms per view (medians), voxels, clusters.
"""

import json
import pathlib
import statistics
import sys
import time

import numpy as np
import open3d as o3d

REPEATS = 5
VOXEL_M = 0.005
PLANE_M = 0.005
MAX_HEIGHT_M = 0.6
# Points of each view the table plane is fitted on (graspgraph's grid sample holds as many).
PLANE_SAMPLE_PER_VIEW = 12_000


def fuse(clouds):
    stages = {}
    # The plane from a sparse sample of every view, as graspgraph fits it: on the voxels of the
    # merged views the floor seen past the table's edge would hold the most points.
    clock = time.perf_counter()
    sample = o3d.geometry.PointCloud()
    for c in clouds:
        sample += c.uniform_down_sample(max(1, len(c.points) // PLANE_SAMPLE_PER_VIEW))
    (a, b, c, d), _ = sample.segment_plane(PLANE_M, 3, 1000)
    normal = np.array([a, b, c])
    if normal[2] < 0:
        normal, d = -normal, -d
    stages["plane"] = time.perf_counter() - clock
    clock = time.perf_counter()
    down = [c.voxel_down_sample(VOXEL_M) for c in clouds]
    stages["voxelize"] = time.perf_counter() - clock
    clock = time.perf_counter()
    merged = o3d.geometry.PointCloud()
    for part in down:
        merged += part
    merged = merged.voxel_down_sample(VOXEL_M)
    height = np.asarray(merged.points) @ normal + d
    keep = np.flatnonzero((height > PLANE_M) & (height < MAX_HEIGHT_M)).tolist()
    above = merged.select_by_index(keep)
    stages["merge"] = time.perf_counter() - clock
    clock = time.perf_counter()
    kept, _ = above.remove_statistical_outlier(20, 2.0)
    stages["outliers"] = time.perf_counter() - clock
    clock = time.perf_counter()
    labels = np.asarray(kept.cluster_dbscan(0.01, 3))
    stages["cluster"] = time.perf_counter() - clock
    clusters = int(labels.max()) + 1 if labels.size else 0
    return stages, len(kept.points), clusters


def main() -> None:
    paths = sorted(pathlib.Path(sys.argv[1]).glob("view_*.ply"))
    if not paths:
        sys.exit(f"no view_*.ply in {sys.argv[1]}")
    clouds = [o3d.io.read_point_cloud(str(p)) for p in paths]
    runs = [fuse(clouds) for _ in range(REPEATS)]
    views = len(clouds)
    per_view = lambda seconds: seconds * 1e3 / views
    names = runs[0][0].keys()
    print(json.dumps({
        "ms_per_view": statistics.median(per_view(sum(r[0].values())) for r in runs),
        "stages_ms": {n: statistics.median(per_view(r[0][n]) for r in runs) for n in names},
        "voxels": runs[0][1],
        "clusters": runs[0][2],
    }))


if __name__ == "__main__":
    main()
