"""mini-ROAD's test split: videos no training or validation window comes from (docs/mini_road.md, "The test split").

One ROAD-format folder (the layout of a mini-ROAD build) whose videos have split_ids ``["test", <part>]``:

- ``test_like_training``: batches of videos, each planned exactly like a training build of the profile
  (the same video count and lengths, :func:`sglib.synth.build._episodes` and ``_deal`` with the profile's own
  run counts), so its windows are drawn like the training windows;
- ``test_dense``: batches planned the same way but with at least ``min_runs`` runs of every non-Mov class per
  batch and rare runs (turns, MovRht, MovLft, Ovtak) of at least ``min_rare`` frames: more episodes per minute,
  so more transitions and more windows of the rare classes, less cruising and fewer Mov windows.

Nothing is shared with the training build of the same (profile, seed): its plan draws from ``[seed, 0]`` and its
videos from ``[seed, 1, k]``; a test batch plans from ``[seed, 2, part, batch]`` and its videos simulate from
``[seed, 2, part, batch, k]``, with indices from :data:`FIRST_INDEX` so the difficulty streams
``[seed, index, 7919, mechanism]`` differ too, and names the training build does not use.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sglib.core.atomic import atomic_folder, atomic_path, write_json
from sglib.core.cache import Cache
from sglib.core.errors import InputError
from sglib.synth import vocab as V
from sglib.synth.annotations import video_record
from sglib.synth.build import (
    ANNOTATION_FILE,
    GENERATOR_VERSION,
    META_FILE,
    _check_seed,
    _compact,
    _deal,
    _episodes,
    _named,
    _profile,
    _simulate,
    _video_names,
    _workers,
    build_video,
    mini_road_folder,
    plan,
)
from sglib.synth.camera import HEIGHT, WIDTH
from sglib.synth.causes import CAUSES_FILE, CAUSES_VERSION, write_causes
from sglib.synth.difficulty import check_level
from sglib.synth.params import FPS
from sglib.synth.pool import map_jobs
from sglib.synth.render import KEEP_EVERY

TEST_VERSION = 1
TEST_STREAM = 2  # the training build uses streams 0 (plan) and 1 (videos)
FIRST_INDEX = 100  # test video indices start here (training videos: 0 .. videos - 1)
LIKE, DENSE = "test_like_training", "test_dense"


@dataclass(frozen=True)
class Part:
    """``batches`` of the profile's videos; ``min_runs`` / ``min_rare`` replace the profile's (None: keep it)."""

    name: str
    batches: int
    min_runs: int | None = None
    min_rare: int | None = None


#: The parts of each profile's test split.
PARTS = {
    "paper": (Part(LIKE, 1), Part(DENSE, 3, min_runs=50, min_rare=48)),
    "smoke": (Part(LIKE, 1), Part(DENSE, 1)),
}


def _part_profile(profile: str, part: Part):
    prof = _profile(profile)
    return replace(prof, min_runs=part.min_runs or prof.min_runs, min_rare=part.min_rare or prof.min_rare)


def plan_test(profile: str = "paper", seed: int = 0, level: int = 0) -> list[dict]:
    """One job per test video (the fields of :func:`sglib.synth.build.plan`), part by part, batch by batch."""
    prof = _profile(profile)
    check_level(level)
    _check_seed(seed)
    jobs = []
    for p, part in enumerate(PARTS[profile]):
        shape = _part_profile(profile, part)
        for b in range(part.batches):
            rng = np.random.default_rng([seed, TEST_STREAM, p, b])
            numf = rng.integers(int(prof.minutes[0] * 60 * FPS), int(prof.minutes[1] * 60 * FPS) + 1, prof.videos)
            v0 = rng.uniform(7.5, 10.0, prof.videos)
            dealt = _deal(rng, _episodes(rng, shape, numf), numf, v0)
            jobs += [
                {
                    "index": FIRST_INDEX + len(jobs) + k,
                    "seed": [seed, TEST_STREAM, p, b, k],
                    "numf": int(numf[k]),
                    "episodes": dealt[k],
                    "v0": float(v0[k]),
                    "split_ids": ["test", part.name],
                }
                for k in range(prof.videos)
            ]
    taken = {job["video"] for job in plan(profile, seed)}
    names = [
        n for n in _video_names(np.random.default_rng([seed, TEST_STREAM]), len(jobs) + len(taken)) if n not in taken
    ][: len(jobs)]
    return [{**job, "video": name, **({"level": level} if level else {})} for job, name in zip(jobs, names)]


def _db(results) -> str:
    """The annotation file's text from (name, db entry text) pairs, in order."""
    head = _compact(V.header())
    return head[:-1] + ',"db":{' + ",".join(f"{json.dumps(name)}:{text}" for name, text in results) + "}}"


def _record(job: dict) -> tuple[str, str]:
    """One video's db entry without rendering (the same text as :func:`sglib.synth.build.build_video`'s)."""
    world, obs, ego, annotated, rng = _simulate(job, record=False)
    return job["video"], _compact(
        video_record(world, obs, ego, annotated, job["split_ids"], f"v{job['index']:02d}", rng)
    )


def write_annotations(root, profile: str = "paper", seed: int = 0, level: int = 0) -> Path:
    """Only the annotation file of the test split, into the folder ``root`` (simulated, not rendered: for counts)."""
    jobs = plan_test(profile, seed, level)
    results = map_jobs(_record, [(job,) for job in jobs], _workers(profile, jobs))
    path = Path(root) / ANNOTATION_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(_db(results), encoding="utf-8")
    return path


def generate_test_split(root, profile: str = "paper", seed: int = 0, level: int = 0) -> Path:
    """Write the test split into ``root`` (a new or empty folder) in a mini-ROAD build's layout; returns ``root``."""
    start = time.perf_counter()
    jobs = plan_test(profile, seed, level)
    root = Path(root).expanduser().resolve()
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise InputError(f"{root}: the test split is written into a new or empty folder; this one is not empty")
    root.mkdir(parents=True, exist_ok=True)
    results = map_jobs(build_video, [(job, str(root), True) for job in jobs], _workers(profile, jobs))
    with atomic_path(root / ANNOTATION_FILE) as tmp:
        tmp.write_text(_db([(name, text) for name, text, _, _ in results]), encoding="utf-8")
    write_causes(root, [(name, sidecar) for name, _, _, sidecar in results])
    total = _named({key: np.sum([c[key] for _, _, c, _ in results], axis=0).tolist() for key in results[0][2]})
    parts = {
        part.name: {
            "batches": part.batches,
            "videos": [job["video"] for job in jobs if part.name in job["split_ids"]],
            "min_runs": _part_profile(profile, part).min_runs,
            "min_rare": _part_profile(profile, part).min_rare,
        }
        for part in PARTS[profile]
    }
    meta = {
        "generator": "sglib.synth",
        "version": GENERATOR_VERSION,
        "split": "test",
        "test_version": TEST_VERSION,
        "profile": profile,
        "seed": seed,
        **({"level": level} if level else {}),
        "videos": len(jobs),
        "parts": parts,
        "width": WIDTH,
        "height": HEIGHT,
        "fps": FPS,
        "kept_every": KEEP_EVERY,
        "counts": total,
        "per_video": {name: _named(c) for name, _, c, _ in results},
        "causes": CAUSES_FILE,
        "causes_version": CAUSES_VERSION,
        "build_seconds": round(time.perf_counter() - start, 2),
    }
    write_json(root / META_FILE, meta)
    return root


def split_folder(cache: Cache, profile: str = "paper", seed: int = 0, level: int = 0) -> Path:
    """The ``cache`` folder of the (profile, seed, level) test split: the training build's folder name
    plus ``-test<v>``."""
    train = mini_road_folder(cache, profile, seed, level)
    return train.with_name(f"{train.name}-test{TEST_VERSION}")


def ensure_test_split(cache: Cache, profile: str = "paper", seed: int = 0, level: int = 0) -> Path:
    """The test split in ``cache`` of (profile, seed, level), generated on first use (in a temporary
    sibling renamed into place when complete: :func:`sglib.core.atomic.atomic_folder`)."""
    return atomic_folder(
        split_folder(cache, profile, seed, level), lambda tmp: generate_test_split(tmp, profile, seed, level), META_FILE
    )
