"""What mini-ROAD's annotators write: noisy ego labels, unannotated stretches, the ROAD record of a video.

Label noise, as in hand-made annotation: every boundary between two ego actions moves by a
few frames (Gaussian, sd :data:`BOUNDARY_SD`); near some starts and ends of stops, where the ego
crawls, a short burst swaps AV-Stop and AV-Mov (:data:`FLICKER`), and rarely anywhere
(:data:`BURSTS_PER_1000`). A few short stretches of cruising are left unannotated
(``annotated`` 0), as in ROAD.
"""

from __future__ import annotations

import numpy as np

from sglib.synth import vocab as V
from sglib.synth.camera import HEIGHT, WIDTH, Observation
from sglib.synth.params import FPS, MOV, STOP
from sglib.synth.world import World

BOUNDARY_SD = 4.0  # frames
BOUNDARY_MAX = 10
FLICKER = 0.15  # share of Stop boundaries with a short Stop <-> Mov confusion within 2 s of them
BURSTS_PER_1000 = 0.15  # Stop <-> Mov confusions anywhere, per 1000 frames
UNANNOTATED_PER_VIDEO = 1.0  # mean number of unannotated stretches per 8 min, beyond the first
NO_ANNOS_KEY = 0.5  # share of annotated frames without agents that carry no 'annos' key
BOX_OVERSHOOT = 0.3  # share of boxes touching the right/bottom edge written slightly past 1 (<= 1.01)


def annotator_labels(world: World, rng: np.random.Generator) -> np.ndarray:
    """The ego action an annotator writes per frame: the true one with shifted boundaries and bursts."""
    true = world.label
    seen = true.copy()
    cuts = np.flatnonzero(true[1:] != true[:-1]) + 1
    edges = np.concatenate([[0], cuts, [len(true)]])
    for i, t in enumerate(cuts):
        limit = min(BOUNDARY_MAX, (t - edges[i]) // 3, (edges[i + 2] - t) // 3)
        shift = int(np.clip(round(rng.normal(0.0, BOUNDARY_SD)), -limit, limit))
        if shift > 0:
            seen[t : t + shift] = true[t - 1]
        elif shift < 0:
            seen[t + shift : t] = true[t]
    stop_edges = cuts[(true[cuts] == STOP) | (true[cuts - 1] == STOP)]
    flicker = stop_edges[rng.random(len(stop_edges)) < FLICKER]  # the ego crawls: Stop or Mov?
    anywhere = rng.choice(len(true), size=rng.poisson(BURSTS_PER_1000 * len(true) / 1000))
    for t in np.concatenate([flicker + rng.integers(-2 * FPS, 2 * FPS, len(flicker)), anywhere]):
        t = int(np.clip(t, 0, len(true) - 1))
        n = int(rng.integers(3, 9))
        seen[t : t + n] = np.where(
            true[t : t + n] == STOP, MOV, np.where(true[t : t + n] == MOV, STOP, seen[t : t + n])
        )
    return seen


def annotated_mask(world: World, rng: np.random.Generator) -> np.ndarray:
    """True where a frame is annotated; a few stretches inside cruising are not."""
    annotated = np.ones(world.n, bool)
    for _ in range(1 + rng.poisson(UNANNOTATED_PER_VIDEO * world.n / 5760)):
        n = int(rng.integers(12, 100))
        ok = np.flatnonzero(np.convolve(world.cruise, np.ones(n + 24), "valid") == n + 24)
        if len(ok):
            t = int(rng.choice(ok)) + 12
            annotated[t : t + n] = False
    return annotated


def box_id(track: int) -> str:
    """The key of a track's box in a frame's ``annos`` (one box per track and frame)."""
    return f"b{track}"


class _Ids:
    """Cached conversion of a box's label bits to ROAD id lists."""

    def __init__(self):
        self.lists: dict[int, list[int]] = {}
        self.pairs: dict[tuple[str, int, int], tuple[list[int], list[int]]] = {}

    def of(self, mask: int) -> list[int]:
        if mask not in self.lists:
            self.lists[mask] = V.ids_of(mask)
        return self.lists[mask]

    def combos(self, agent: str, actions: int, locs: int) -> tuple[list[int], list[int]]:
        key = (agent, actions, locs)
        if key not in self.pairs:
            act = [V.ALL_ACTION_LABELS[i] for i in self.of(actions)]
            loc = [V.ALL_LOC_LABELS[i] for i in self.of(locs)]
            self.pairs[key] = (
                [V.DUPLEX_ID[f"{agent}-{a}"] for a in act],
                [V.TRIPLET_ID[f"{agent}-{a}-{lc}"] for a in act for lc in loc],
            )
        return self.pairs[key]


def _tube_add(tubes: dict, open_: dict, kind: str, uid: str, label: int, frame: str, number: int, bid: str):
    key = (kind, label)
    current = open_.get(key)
    if current is None or current[1] != number - 1:
        tube = f"{uid}-{kind}{label}-{number}"
        tubes[tube] = {"label_id": label, "annos": {}}
        current = [tube, number]
    tubes[current[0]]["annos"][frame] = bid
    current[1] = number
    open_[key] = current


def video_record(
    world: World,
    obs: Observation,
    ego: np.ndarray,
    annotated: np.ndarray,
    split_ids: list[str],
    code: str,
    rng: np.random.Generator,
) -> dict:
    """db[video] of a ROAD annotation file; ``code`` prefixes the video's tube uids."""
    n = world.n
    ids = _Ids()
    boxes = np.round(obs.box / [WIDTH, HEIGHT, WIDTH, HEIGHT], 4)
    edge = boxes >= 1.0
    edge[:, :2] = False
    boxes = np.where(
        edge & (rng.random(boxes.shape) < BOX_OVERSHOOT), np.round(1.0 + rng.uniform(0.0, 0.01, boxes.shape), 4), boxes
    )
    keep = annotated[obs.frame]
    frame_rows = np.searchsorted(obs.frame, np.arange(n + 1))
    agents = [t.agent for t in world.tracks]
    uids = [f"{code}t{i:04d}" for i in range(len(world.tracks))]
    frames, per_box = {}, [None] * len(obs.frame)
    for t in range(n):
        key = str(t + 1)
        entry = {
            "annotated": int(annotated[t]),
            "rgb_image_id": t + 1,
            "input_image_id": t + 1,
            "width": WIDTH,
            "height": HEIGHT,
        }
        frames[key] = entry
        if not annotated[t]:
            continue
        entry["av_action_ids"] = [int(ego[t])]
        annos = {}
        for i in range(frame_rows[t], frame_rows[t + 1]):
            track = int(obs.track[i])
            agent = agents[track]
            actions, locs = int(obs.actions[i]), int(obs.locs[i])
            duplex, triplet = ids.combos(agent, actions, locs)
            bid = box_id(track)
            annos[bid] = {
                "box": boxes[i].tolist(),
                "agent_ids": [V.AGENT_ID[agent]],
                "action_ids": ids.of(actions),
                "loc_ids": ids.of(locs),
                "duplex_ids": duplex,
                "triplet_ids": triplet,
                "tube_uid": uids[track],
            }
            per_box[i] = (bid, duplex, triplet)
        if annos or rng.random() >= NO_ANNOS_KEY:
            entry["annos"] = annos
    tubes = {kind: {} for kind in ("agent", "action", "loc", "duplex", "triplet")}
    by_track = np.lexsort((obs.frame, obs.track))
    open_: dict = {}
    last_track = -1
    for i in by_track[keep[by_track]]:
        track, number = int(obs.track[i]), int(obs.frame[i]) + 1
        if track != last_track:
            open_, last_track = {}, track
            tubes["agent"][uids[track]] = {"label_id": V.AGENT_ID[agents[track]], "annos": {}}
        bid, duplex, triplet = per_box[i]
        frame = str(number)
        tubes["agent"][uids[track]]["annos"][frame] = bid
        for kind, labels in (
            ("action", ids.of(int(obs.actions[i]))),
            ("loc", ids.of(int(obs.locs[i]))),
            ("duplex", duplex),
            ("triplet", triplet),
        ):
            for label in labels:
                _tube_add(tubes[kind], open_, kind[0], uids[track], label, frame, number, bid)
    return {
        "split_ids": split_ids,
        "numf": n,
        "frames": frames,
        "frame_labels": np.where(annotated, ego, -1).astype(int).tolist(),
        **{f"{kind}_tubes": tubes[kind] for kind in tubes},
        "av_action_tubes": _ego_tubes(ego, annotated, code),
    }


def _ego_tubes(ego: np.ndarray, annotated: np.ndarray, code: str) -> dict:
    """Runs of one ego action over annotated frames, as frame spans (1-based, inclusive)."""
    label = np.where(annotated, ego, -1)
    cuts = np.concatenate([[0], np.flatnonzero(label[1:] != label[:-1]) + 1, [len(label)]])
    return {
        f"{code}av{k}": {"label_id": int(label[a]), "start_frame": int(a) + 1, "end_frame": int(b)}
        for k, (a, b) in enumerate(zip(cuts[:-1], cuts[1:]))
        if label[a] >= 0
    }
