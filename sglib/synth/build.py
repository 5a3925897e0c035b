"""mini-ROAD: a small driving world written in ROAD's exact layout and annotation schema.

``generate(root, profile=..., seed=...)`` writes::

    <root>/road_trainval_v1.0.json         ROAD's schema (docs/road_format.md), compact JSON
    <root>/rgb-images/<video>/NNNNN.jpg    frames 1, 6, 11, ... (the pipeline's 5x downsampling)
    <root>/depth/<video>/NNNNN.png         their true RID, uint16 = round(RID * 65535)
    <root>/causes.json                     per annotated frame: box ids of the causes and decoys
    <root>/MINI_ROAD.json                  generator metadata: profile, seed, version, counts, time

A dataset is planned as a whole so the ego-action shares over annotated frames follow ROAD
trainval's: the number of runs of each class and their lengths are drawn around ROAD's and
scaled to its frame shares, then composed into episodes (:mod:`sglib.synth.world`) dealt to
the videos. Each video is simulated from its own seed (:class:`numpy.random.SeedSequence` of
the dataset seed and the video index), so a seed gives byte-identical JSON whatever the number
of worker processes. docs/mini_road.md explains the world, its causes, ambiguity and noise.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sglib.core.cache import MINI_ROAD, Cache
from sglib.synth import vocab as V
from sglib.core.atomic import atomic_folder, atomic_path, write_json
from sglib.core.errors import InputError
from sglib.core.road_layout import ANNOTATION_FILE
from sglib.core.proximity import NUM_PROXIMITY, PROXIMITY_CLASSES, proximity_from_rid
from sglib.synth.annotations import annotated_mask, annotator_labels, video_record
from sglib.synth.camera import HEIGHT, WIDTH, observe
from sglib.synth.causes import CAUSES_FILE, CAUSES_VERSION, frame_causes, write_causes
from sglib.synth.difficulty import (
    BOUNDARIES,
    DECOYS,
    HIDE,
    JITTER,
    check_level,
    hide_cues,
    jitter_cues,
    shift_boundaries,
    stream,
)
from sglib.core.workers import worker_count
from sglib.synth.pool import map_jobs
from sglib.synth.render import KEEP_EVERY, render_video
from sglib.synth.params import DECOY_RATE, FPS, MOVLFT, MOVRHT, OVTAK, STOP, TURLFT, TURRHT
from sglib.synth.world import World, episode_frames

GENERATOR_VERSION = 2  # 2: no box fills the whole image (synth.camera._fills_view)
META_FILE = "MINI_ROAD.json"

#: ROAD trainval (18 videos): annotated frames and runs (AV-action tubes) per ego action.
ROAD_FRAMES = (24511, 69427, 3102, 3349, 390, 495, 506)
ROAD_RUNS = (88, 192, 41, 49, 14, 14, 10)
ROAD_TOTAL = sum(ROAD_FRAMES)

#: Run lengths (frames): lognormal spread and bounds per class, before scaling to the share.
RUN_SPREAD = {
    STOP: (0.75, 30, 1200),
    TURRHT: (0.3, 40, 160),
    TURLFT: (0.3, 36, 150),
    MOVRHT: (0.3, 16, 60),
    MOVLFT: (0.3, 18, 70),
    OVTAK: (0.3, 30, 100),
}
MIN_CRUISE = 0.12  # share of every video kept for cruising
MAX_STOP_SHARE = 0.4  # longest stop, as a share of the shortest video
TURN_STOPS = 0.3  # at most this share of the stops comes right before a turn
SHORT_STOP = 20 * FPS
#: Causes of stops not followed by a turn, for short and long stops ("none": nothing visible).
STOP_CAUSES_SHORT = {"lead": 0.28, "ped": 0.32, "none": 0.2, "light": 0.13, "yield": 0.07}
STOP_CAUSES_LONG = {"light": 0.66, "lead": 0.16, "none": 0.14, "yield": 0.04}


@dataclass(frozen=True)
class Profile:
    """Dataset size: ``videos`` of ``minutes`` (range) each; per ego class at least ``min_runs`` runs."""

    videos: int
    minutes: tuple[float, float]
    min_runs: int
    min_rare: int  # shortest run of the rare classes (MovRht, MovLft, Ovtak) and turns, frames
    workers: int  # processes; 0 = one per CPU


PROFILES = {
    "paper": Profile(videos=18, minutes=(7.6, 8.4), min_runs=1, min_rare=16, workers=0),
    "smoke": Profile(videos=4, minutes=(1.9, 2.1), min_runs=2, min_rare=60, workers=1),
}


def _profile(name: str) -> Profile:
    if name not in PROFILES:
        raise InputError(f"unknown mini-ROAD profile {name!r} (choose from {', '.join(PROFILES)})")
    return PROFILES[name]


def _check_seed(seed) -> int:
    if type(seed) is not int or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    return seed


# ---------------------------------------------------------------------- planning
def _run_lengths(rng, count: int, total: float, spread: float, lo: int, hi: int) -> list[int]:
    """``count`` lognormal run lengths within [lo, hi] rescaled to sum to about ``total``."""
    x = rng.lognormal(0.0, spread, count)
    for _ in range(8):
        x = np.clip(x * total / x.sum(), lo, hi)
    x = np.round(x).astype(int)
    return [int(v) for v in x]


def _episodes(rng, profile: Profile, numf: np.ndarray) -> list[dict]:
    """ROAD-like runs of every non-Mov ego action, composed into episodes."""
    runs = {}
    total_frames = int(numf.sum())
    for c, (spread, lo, hi) in RUN_SPREAD.items():
        count = max(profile.min_runs, round(ROAD_RUNS[c] * total_frames / ROAD_TOTAL))
        if c == STOP:
            hi = min(hi, int(MAX_STOP_SHARE * numf.min()))
        else:
            lo = max(lo, profile.min_rare)
        runs[c] = _run_lengths(rng, count, ROAD_FRAMES[c] * total_frames / ROAD_TOTAL, spread, lo, hi)
    pairs = max(len(runs[MOVRHT]), len(runs[MOVLFT]))
    for c in (MOVRHT, MOVLFT):  # one of each per bypass; scaled to keep the class total
        have = runs[c]
        runs[c] = _run_lengths(rng, pairs, sum(have), 0.3, min(have), max(have))
    stops = list(rng.permutation(runs[STOP]))
    keep = len(stops) - int(TURN_STOPS * len(stops))  # stops left for lights, queues, zebras
    episodes = []
    for c, turn, p_light, p_yield in ((TURRHT, "R", 0.3, 0.35), (TURLFT, "L", 0.3, 0.12)):
        for n in runs[c]:
            u = rng.random()
            cause = "light" if u < p_light else ("yield" if u < p_light + p_yield else None)
            stop = int(stops.pop()) if cause and len(stops) > keep else 0
            episodes.append(
                {"kind": "junction", "turn": turn, "turn_len": n, "stop": stop, "cause": cause if stop else None}
            )
    for stop in stops:
        p = STOP_CAUSES_SHORT if stop <= SHORT_STOP else STOP_CAUSES_LONG
        kind = str(rng.choice(list(p), p=list(p.values())))
        if kind in ("light", "yield"):
            episodes.append({"kind": "junction", "stop": int(stop), "cause": kind})
        else:
            episodes.append({"kind": kind, "stop": int(stop)})
    for right, left in zip(runs[MOVRHT], runs[MOVLFT]):
        first = "R" if rng.random() < 0.65 else "L"
        episodes.append(
            {
                "kind": "bypass",
                "first": first,
                "len1": right if first == "R" else left,
                "len2": left if first == "R" else right,
            }
        )
    episodes += [{"kind": "overtake", "len": n} for n in runs[OVTAK]]
    return episodes


def _deal(rng, episodes: list[dict], numf: np.ndarray, v0: np.ndarray) -> list[list[dict]]:
    """Give each episode (longest first) to a random video with room, favouring the emptiest."""
    room = numf * (1 - MIN_CRUISE)
    dealt = [[] for _ in numf]
    sizes = [max(episode_frames(e, v) for v in v0) for e in episodes]
    for i in sorted(range(len(episodes)), key=lambda i: -sizes[i]):
        left = room - sizes[i]
        fits = np.flatnonzero(left >= 0)
        if not len(fits):
            raise InputError("mini-ROAD plan does not fit its videos; choose a larger profile")
        weight = left[fits] ** 2 + 1.0
        k = int(rng.choice(fits, p=weight / weight.sum()))
        dealt[k].append(episodes[i])
        room[k] -= sizes[i]
    return dealt


def _video_names(rng, count: int) -> list[str]:
    names = set()
    while len(names) < count:
        day = np.datetime64("2014-05-01") + int(rng.integers(0, 450))
        h, m, s = rng.integers(7, 20), rng.integers(0, 60), rng.integers(0, 60)
        names.add(f"{day}-{h:02d}-{m:02d}-{s:02d}_stereo_centre_{int(rng.integers(1, 7)):02d}")
    return sorted(names)


def _splits(rng, count: int) -> list[list[str]]:
    """ROAD-style: three train/val splits; every video is in train_k or val_k for k = 1, 2, 3."""
    per_val = max(1, round(count / 6))
    ranks = rng.permutation(count)
    return [
        [("val" if k * per_val <= rank < (k + 1) * per_val else "train") + f"_{k + 1}" for k in range(3)]
        for rank in ranks
    ]


def plan(profile: str = "paper", seed: int = 0, level: int = 0) -> list[dict]:
    """One job per video: name, seed words, frame count, episodes, cruise speed, split ids
    (and the difficulty ``level`` when not 0: it changes nothing in the plan)."""
    prof = _profile(profile)
    check_level(level)
    rng = np.random.default_rng([_check_seed(seed), 0])
    numf = rng.integers(int(prof.minutes[0] * 60 * FPS), int(prof.minutes[1] * 60 * FPS) + 1, prof.videos)
    v0 = rng.uniform(7.5, 10.0, prof.videos)
    dealt = _deal(rng, _episodes(rng, prof, numf), numf, v0)
    names, splits = _video_names(rng, prof.videos), _splits(rng, prof.videos)
    jobs = [
        {
            "video": names[k],
            "index": k,
            "seed": [seed, 1, k],
            "numf": int(numf[k]),
            "episodes": dealt[k],
            "v0": float(v0[k]),
            "split_ids": splits[k],
        }
        for k in range(prof.videos)
    ]
    return [{**job, "level": level} for job in jobs] if level else jobs


# ---------------------------------------------------------------------- building
def _simulate(job: dict, record: bool = True):
    """A video's world, what its camera sees, the annotators' ego labels and annotated frames, its rng.

    A difficulty level above 0 (:mod:`sglib.synth.difficulty`) adds its changes from streams of its own.
    """
    rng = np.random.default_rng(job["seed"])
    level = job.get("level", 0)
    world = World(rng, job["numf"], job["episodes"], job["v0"], force=("EmVeh", "Mobike"), record=record or level > 0)
    if level:
        world.extra_decoys = (DECOY_RATE[level] - 1.0, stream(job, DECOYS))
    world.simulate()
    if level:
        jitter_cues(world, level, stream(job, JITTER))
    obs = observe(world)
    if level:
        obs = hide_cues(world, obs, level, stream(job, HIDE))
    ego = annotator_labels(world, rng)
    if level:
        ego = shift_boundaries(ego, level, stream(job, BOUNDARIES))
    annotated = annotated_mask(world, rng)
    return world, obs, ego, annotated, rng


def _compact(obj) -> str:
    return json.dumps(obj, separators=(",", ":"))


def video_causes(job: dict) -> tuple[str, str, int, int]:
    """One video's causes sidecar entry as JSON text, with its annotated frames and boxes (no rendering)."""
    world, obs, _, annotated, _ = _simulate(job)
    return (
        job["video"],
        _compact(frame_causes(world, obs, annotated)),
        int(annotated.sum()),
        int(annotated[obs.frame].sum()),
    )


def build_video(job: dict, root: str, causes: bool = True) -> tuple[str, str, dict, str | None]:
    """Simulate, annotate and render one video.

    Returns (name, db entry as JSON text, counts, causes sidecar entry as JSON text or None).
    """
    world, obs, ego, annotated, rng = _simulate(job, record=causes)
    record = video_record(world, obs, ego, annotated, job["split_ids"], f"v{job['index']:02d}", rng)
    images = render_video(Path(root), job["video"], world, obs)
    on = annotated[obs.frame]
    agent_index = np.array([V.AGENT_LABELS.index(t.agent) for t in world.tracks])
    counts = {
        "frames": world.n,
        "annotated_frames": int(annotated.sum()),
        "ego_frames": np.bincount(ego[annotated], minlength=7).tolist(),
        "true_ego_frames": np.bincount(world.label[annotated], minlength=7).tolist(),
        "boxes": int(on.sum()),
        "tracks": len(np.unique(obs.track[on])),
        "agent_boxes": np.bincount(agent_index[obs.track[on]], minlength=len(V.AGENT_LABELS)).tolist(),
        "proximity_boxes": np.bincount(proximity_from_rid(obs.rid[on]), minlength=NUM_PROXIMITY).tolist(),
        "images": images,
    }
    sidecar = _compact(frame_causes(world, obs, annotated)) if causes else None
    return job["video"], _compact(record), counts, sidecar


def _workers(profile: str, jobs: list) -> int:
    return worker_count(_profile(profile).workers, len(jobs))


def generate(root, *, profile: str = "paper", seed: int = 0, causes: bool = True, level: int = 0) -> Path:
    """Write a mini-ROAD dataset into ``root`` (created; must be empty if it exists); returns ``root``.

    ``causes``: also write the causes sidecar (it changes no other file). ``level``: the
    difficulty (0-2, :mod:`sglib.synth.difficulty`; 0 is the default world).
    """
    start = time.perf_counter()
    jobs = plan(profile, seed, level)
    root = Path(root).expanduser().resolve()
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise InputError(f"{root}: mini-ROAD writes into a new or empty folder; this one is not empty")
    root.mkdir(parents=True, exist_ok=True)
    results = map_jobs(build_video, [(job, str(root), causes) for job in jobs], _workers(profile, jobs))
    head = _compact(V.header())
    db = ",".join(f"{json.dumps(name)}:{text}" for name, text, _, _ in results)
    with atomic_path(root / ANNOTATION_FILE) as tmp:
        tmp.write_text(head[:-1] + ',"db":{' + db + "}}", encoding="utf-8")
    if causes:
        write_causes(root, [(name, sidecar) for name, _, _, sidecar in results])
    per_video = {name: _named(c) for name, _, c, _ in results}
    total = _named({key: np.sum([c[key] for _, _, c, _ in results], axis=0).tolist() for key in results[0][2]})
    meta = {
        "generator": "sglib.synth",
        "version": GENERATOR_VERSION,
        "profile": profile,
        "seed": seed,
        **({"level": level} if level else {}),
        "videos": len(jobs),
        "width": WIDTH,
        "height": HEIGHT,
        "fps": FPS,
        "kept_every": KEEP_EVERY,
        "counts": total,
        "per_video": per_video,
        "build_seconds": round(time.perf_counter() - start, 2),
    }
    if causes:
        meta.update(causes=CAUSES_FILE, causes_version=CAUSES_VERSION)
    write_json(root / META_FILE, meta)
    return root


def _named(counts: dict) -> dict:
    """Counts with per-class lists turned into {class name: count}."""
    names = {
        "ego_frames": V.AV_ACTION_LABELS,
        "true_ego_frames": V.AV_ACTION_LABELS,
        "agent_boxes": V.AGENT_LABELS,
        "proximity_boxes": PROXIMITY_CLASSES,
    }
    return {key: dict(zip(names[key], value)) if key in names else value for key, value in counts.items()}


def mini_road_folder(cache: Cache, profile: str = "paper", seed: int = 0, level: int = 0) -> Path:
    """The ``cache`` folder of the (profile, seed, level) build, whether or not it is built yet:
    ``<profile>-seed<seed>-v<version>`` at level 0, ``<profile>-seed<seed>-level<L>-v<version>`` above."""
    _profile(profile)
    _check_seed(seed)
    tag = f"-level{check_level(level)}" if level else ""
    return cache.path(MINI_ROAD, f"{profile}-seed{seed}{tag}-v{GENERATOR_VERSION}")


def ensure_dataset(cache: Cache, profile: str = "paper", seed: int = 0, level: int = 0) -> Path:
    """The build of (profile, seed) in ``cache`` (:func:`mini_road_folder`), generated on first use
    (:func:`sglib.core.atomic.atomic_folder`); a complete build without the causes sidecar, or with
    one of another :data:`~sglib.synth.causes.CAUSES_VERSION`, gets it (re)written."""
    final = mini_road_folder(cache, profile, seed, level)
    if (final / META_FILE).is_file():
        if not (final / CAUSES_FILE).is_file() or _causes_version(final) != CAUSES_VERSION:
            add_causes(final, profile, seed, level)
        return final
    return atomic_folder(final, lambda tmp: generate(tmp, profile=profile, seed=seed, level=level), META_FILE)


def _causes_version(root: Path) -> int | None:
    """The causes sidecar version a build's metadata records (None: unreadable or unrecorded)."""
    try:
        return json.loads((root / META_FILE).read_text(encoding="utf-8")).get("causes_version")
    except (OSError, ValueError, AttributeError):
        return None


def add_causes(root: Path, profile: str, seed: int, level: int = 0) -> Path:
    """Write the causes sidecar into the complete (profile, seed) build at ``root``; returns its path.

    Re-runs only the deterministic world simulation of each video (no annotation or image is
    written) and checks its annotated frames and boxes against the build's metadata first.
    """
    jobs = plan(profile, seed, level)
    results = map_jobs(video_causes, [(job,) for job in jobs], _workers(profile, jobs))
    try:
        meta = json.loads((root / META_FILE).read_text(encoding="utf-8"))
        have = {name: (c["annotated_frames"], c["boxes"]) for name, c in meta["per_video"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise InputError(f"{root / META_FILE}: not mini-ROAD metadata ({exc!r}); delete {root} to rebuild") from None
    for name, _, frames, boxes in results:
        if have.get(name) != (frames, boxes):
            raise InputError(
                f"{root}: video {name} is not what this generator builds for {profile!r} seed {seed}; "
                f"delete the folder to rebuild"
            )
    path = write_causes(root, [(name, text) for name, text, _, _ in results])
    meta.update(causes=CAUSES_FILE, causes_version=CAUSES_VERSION)
    write_json(root / META_FILE, meta)
    return path
