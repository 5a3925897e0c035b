"""Decode speed of ROAD-sized videos through :func:`sglib.data.video.read_frames` (one process).

    .venv/bin/python benchmarks/video_decode.py [--frames 240] [--every 5]

Writes a 1280x960, 12 fps mp4v video of moving shapes on a textured road (ROAD's size and
rate), then times one pass keeping every frame and one keeping every ``--every``-th (the
paper's 5-fold downsampling: the frames ``sglib depth`` needs). Prints one JSON object: frames
kept per second and frames decoded per second of each pass. Not part of benchmarks/run.py.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def write_video(path: Path, frames: int, height: int = 960, width: int = 1280) -> None:
    import cv2

    rng = np.random.default_rng(0)
    texture = rng.integers(0, 40, (height, width, 3), dtype=np.uint8)
    rows = np.linspace(60, 200, height, dtype=np.uint8)[:, None, None]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 12.0, (width, height))
    for k in range(frames):
        image = texture + rows
        for i in range(6):  # "agents" moving across the frame
            x, y = (80 * i + 9 * k) % (width - 120), height // 2 + 40 * (i % 3)
            cv2.rectangle(image, (x, y), (x + 120, y + 90), (40 * i, 200 - 30 * i, 90), -1)
        writer.write(np.roll(texture, k, axis=1) // 4 + image)
    writer.release()


def timed(path: Path, frames: list[int]) -> float:
    from sglib.data.video import read_frames

    started = time.perf_counter()
    for _ in read_frames(path, frames):
        pass
    return time.perf_counter() - started


def main() -> None:
    import cv2

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=240, help="frames in the video (default 240: 20 s)")
    parser.add_argument("--every", type=int, default=5, help="keep every n-th frame in the second pass (default 5)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "video.mp4"
        write_video(path, args.frames)
        every = timed(path, list(range(1, args.frames + 1)))
        kept = list(range(1, args.frames + 1, args.every))
        sparse = timed(path, kept)
    print(
        json.dumps(
            {
                "size": "1280x960",
                "frames": args.frames,
                "opencv": cv2.__version__,
                "all_frames_per_s": round(args.frames / every, 1),
                f"every_{args.every}th": {
                    "kept_per_s": round(len(kept) / sparse, 1),
                    "decoded_per_s": round(kept[-1] / sparse, 1),
                },
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
