"""Counterfactual mini-ROAD folders: every window of a build re-rendered without the agents an intervention removes.

``build_counterfactuals(profile, seed, level, out)`` writes one ROAD folder per intervention
kind (``out/<kind>/``, docs/mini_road.md, "Counterfactual scenes") in the layout of a mini-ROAD
build: the same videos, frame numbers, splits and annotator ego labels as the factual build, with
each intervened window's clip (its input frames up to its label frame) observed by the camera in
the world without the removed tracks (:mod:`sglib.synth.interventions`). Its ``MINI_ROAD.json``
names the build's seed, so the profile's ``estimated`` depth backend draws the same error per
frame as on the factual build; ``counterfactual.json`` gives each intervened window's frames, the
removed boxes and the world's factual and counterfactual action. The same inputs give the same bytes.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from sglib.core.atomic import atomic_folder, atomic_path, write_json
from sglib.core.cache import Cache
from sglib.core.errors import InputError
from sglib.synth import vocab as V
from sglib.synth.annotations import box_id, video_record
from sglib.synth.build import ANNOTATION_FILE, GENERATOR_VERSION, META_FILE, _compact, _simulate, _workers, plan
from sglib.synth.camera import HEIGHT, WIDTH, Observation
from sglib.synth.causes import CAUSES_FILE, CAUSES_VERSION, frame_causes, write_causes
from sglib.synth.difficulty import HIDE, hide_cues, stream
from sglib.synth.interventions import KINDS, Intervention, observe_clip, plan_interventions
from sglib.synth.params import FPS
from sglib.synth.pool import map_jobs
from sglib.synth.render import KEEP_EVERY, render_video
from sglib.synth.test_split import LIKE, plan_test, split_folder

COUNTERFACTUAL_FILE = "counterfactual.json"
COUNTERFACTUAL_VERSION = 1
UNDEFINED = "undefined"
SPLITS = ("train", "test")


def _name(action: int | None) -> str:
    return UNDEFINED if action is None else V.AV_ACTION_LABELS[action]


def video_interventions(job: dict, seq_len: int = 5, stride: int | None = None):
    """A video's simulation (world, observation, annotator labels, annotated frames, rng) and its interventions."""
    world, obs, ego, annotated, rng = _simulate(job)
    return (world, obs, ego, annotated, rng), plan_interventions(world, obs, annotated, KEEP_EVERY, seq_len, stride)


def splice(world, obs: Observation, interventions: list[Intervention], job: dict) -> Observation:
    """``obs`` with each intervention's clip (its first input frame up to its label frame) observed without
    its removed tracks; above level 0 the level's hidden cues stay hidden."""
    parts, outside = [], np.ones(len(obs.frame), bool)
    for iv in interventions:
        lo, hi = iv.frames[0], iv.label_frame
        parts.append(observe_clip(world, lo, hi, iv.removed))
        outside &= (obs.frame < lo) | (obs.frame >= hi)
    fields = Observation.__dataclass_fields__
    rows = {name: np.concatenate([getattr(obs, name)[outside]] + [getattr(p, name) for p in parts]) for name in fields}
    order = np.lexsort((rows["track"], rows["frame"]))
    out = Observation(**{name: value[order] for name, value in rows.items()})
    level = job.get("level", 0)
    return hide_cues(world, out, level, stream(job, HIDE)) if level else out


def _entry(job: dict, iv: Intervention, ego: np.ndarray) -> dict:
    return {
        "video": job["video"],
        "frames": [str(t + 1) for t in iv.frames],
        "label_frame": str(iv.label_frame + 1),
        "kind": iv.kind,
        "removed": [box_id(i) for i in iv.removed],
        "removed_boxes": iv.removed_boxes,
        "episode": iv.episode,
        "label": V.AV_ACTION_LABELS[int(ego[iv.label_frame])],
        "factual": _name(iv.factual),
        "action": _name(iv.action),
    }


def _counts(entries: list[dict]) -> dict:
    """Interventions per episode type and per outcome (changed, unchanged, undefined)."""

    def outcome(e):
        return UNDEFINED if e["action"] == UNDEFINED else ("unchanged" if e["action"] == e["factual"] else "changed")

    return {
        "interventions": len(entries),
        "outcome": dict(sorted(Counter(map(outcome, entries)).items())),
        "episode": dict(sorted(Counter(str(e["episode"]) for e in entries).items())),
        "removed_boxes": sum(e["removed_boxes"] for e in entries),
    }


def _intervened_video(job: dict, root: str, kind: str, seq_len: int, stride: int | None) -> tuple[str, str, list]:
    """One video with the interventions of ``kind`` rendered into ``root``: its db entry text, causes sidecar
    text and sidecar entries."""
    (world, obs, ego, annotated, rng), ivs = video_interventions(job, seq_len, stride)
    ivs = [iv for iv in ivs if iv.kind == kind]
    cf = splice(world, obs, ivs, job)
    record = video_record(world, cf, ego, annotated, job["split_ids"], f"v{job['index']:02d}", rng)
    render_video(Path(root), job["video"], world, cf)
    sidecar = _compact(frame_causes(world, cf, annotated))
    return f"{json.dumps(job['video'])}:{_compact(record)}", sidecar, [_entry(job, iv, ego) for iv in ivs]


def _build_kind(jobs: list[dict], root: Path, kind: str, seq_len: int, stride: int | None, workers: int) -> dict:
    videos = map_jobs(_intervened_video, [(job, str(root), kind, seq_len, stride) for job in jobs], workers)
    texts = [text for text, _, _ in videos]
    entries = [e for _, _, found in videos for e in found]
    with atomic_path(root / ANNOTATION_FILE) as tmp:
        tmp.write_text(_compact(V.header())[:-1] + ',"db":{' + ",".join(texts) + "}}", encoding="utf-8")
    write_causes(root, [(job["video"], sidecar) for job, (_, sidecar, _) in zip(jobs, videos)])
    with atomic_path(root / COUNTERFACTUAL_FILE) as tmp:
        tmp.write_text(
            _compact({"version": COUNTERFACTUAL_VERSION, "kind": kind, "windows": entries}), encoding="utf-8"
        )
    return _counts(entries)


def _jobs(profile: str, seed: int, level: int, split: str) -> list[dict]:
    """The videos intervened on: the build's (``train``) or the test split's part drawn like training (``test``)."""
    if split == "train":
        return plan(profile, seed, level)
    if split == "test":
        return [job for job in plan_test(profile, seed, level) if LIKE in job["split_ids"]]
    raise InputError(f"unknown split {split!r} for counterfactual scenes (choose from {', '.join(SPLITS)})")


def build_counterfactuals(
    profile: str,
    seed: int,
    level: int,
    out,
    *,
    kinds=KINDS,
    videos=None,
    seq_len: int = 5,
    stride: int | None = None,
    split: str = "train",
) -> dict[str, Path]:
    """Write ``out/<kind>/`` for each intervention kind of the (profile, seed, level) build (``split``: see
    :func:`_jobs`); returns the folders.

    ``videos``: indices of the videos to keep (None: all). ``out`` must be new or empty.
    Windows as the data config's (5x downsampling, ``seq_len``, ``stride`` >= ``seq_len``).
    """
    unknown = set(kinds) - set(KINDS)
    if unknown:
        raise InputError(f"unknown intervention kinds {sorted(unknown)} (choose from {', '.join(KINDS)})")
    jobs = [job for job in _jobs(profile, seed, level, split) if videos is None or job["index"] in videos]
    out = Path(out).expanduser().resolve()
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: counterfactual folders are written into a new or empty folder; this one is not empty")
    folders = {}
    for kind in kinds:
        root = out / kind
        root.mkdir(parents=True)
        counts = _build_kind(jobs, root, kind, seq_len, stride, _workers(profile, jobs))
        meta = {
            "generator": "sglib.synth.counterfactual",
            "version": GENERATOR_VERSION,
            "profile": profile,
            "seed": seed,
            "level": level,
            "split": split,
            "kind": kind,
            "videos": len(jobs),
            "width": WIDTH,
            "height": HEIGHT,
            "fps": FPS,
            "kept_every": KEEP_EVERY,
            "counterfactual": COUNTERFACTUAL_FILE,
            "counterfactual_version": COUNTERFACTUAL_VERSION,
            "causes": CAUSES_FILE,
            "causes_version": CAUSES_VERSION,
            "counts": counts,
        }
        write_json(root / META_FILE, meta)
        folders[kind] = root
    return folders


def count_interventions(
    profile: str, seed: int, level: int, seq_len: int = 5, stride: int | None = None, split: str = "train"
) -> dict:
    """Interventions of each kind of a build (counts as in ``MINI_ROAD.json``), simulated without rendering."""
    entries = {kind: [] for kind in KINDS}
    for job in _jobs(profile, seed, level, split):
        (_, _, ego, _, _), ivs = video_interventions(job, seq_len, stride)
        for iv in ivs:
            entries[iv.kind].append(_entry(job, iv, ego))
    return {kind: _counts(found) for kind, found in entries.items()}


def load_counterfactuals(root) -> dict:
    """The ``counterfactual.json`` sidecar of a counterfactual folder."""
    path = Path(root) / COUNTERFACTUAL_FILE
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable counterfactual sidecar ({exc})") from None


def counterfactual_folder(cache: Cache, profile: str = "paper", seed: int = 0, level: int = 0) -> Path:
    """The ``cache`` folder of the test split's counterfactual scenes: the test split's name plus
    ``-counterfactual<v>``."""
    test = split_folder(cache, profile, seed, level)
    return test.with_name(f"{test.name}-counterfactual{COUNTERFACTUAL_VERSION}")


def ensure_counterfactuals(cache: Cache, profile: str = "paper", seed: int = 0, level: int = 0) -> dict[str, Path]:
    """The counterfactual folders in ``cache`` (one per kind) of the (profile, seed, level) test split's part drawn like
    training, built on first use into a temporary sibling renamed into place when complete."""
    done = "kinds.json"  # written last: every kind's folder is complete

    def build(tmp: Path) -> None:
        build_counterfactuals(profile, seed, level, tmp, split="test")
        write_json(tmp / done, {"kinds": list(KINDS), "version": COUNTERFACTUAL_VERSION})

    final = atomic_folder(counterfactual_folder(cache, profile, seed, level), build, done)
    return {kind: final / kind for kind in KINDS}
