"""Times pupil-apriltags on the grey frames `graspgraph bench apriltags --export DIR` wrote.

The detector is built once, before the clock starts, with the settings graspgraph uses on
frames this wide: tag36h11, one thread, quads found on the image decimated by 2, edges
refined, at most one corrected bit. Prints one JSON object: detect_ms (median), detections,
tags_found (over the frames, each detected once untimed).
"""

import json
import pathlib
import statistics
import sys
import time

import numpy as np
from PIL import Image
from pupil_apriltags import Detector

REPEATS = 10


def main() -> None:
    frames = sorted(pathlib.Path(sys.argv[1]).glob("grey_*.png"))
    if not frames:
        sys.exit(f"no grey_*.png in {sys.argv[1]}")
    detector = Detector(
        families="tag36h11",
        nthreads=1,
        quad_decimate=2.0,
        refine_edges=True,
    )
    times, found = [], 0
    for path in frames:
        grey = np.ascontiguousarray(np.asarray(Image.open(path).convert("L")))
        found += sum(1 for d in detector.detect(grey) if d.hamming <= 1)
        for _ in range(REPEATS):
            start = time.perf_counter()
            detector.detect(grey)
            times.append((time.perf_counter() - start) * 1e3)
    print(json.dumps({
        "detect_ms": statistics.median(times),
        "detections": len(times),
        "tags_found": found,
    }))


if __name__ == "__main__":
    main()
