"""Interventions on a mini-ROAD video: a window's scene without some agents, and the world's ego action then.

An intervention removes whole tracks (all causes of the episode that owns the window's label
frame, all decoys in view, or one background agent) and re-runs the camera
(:func:`sglib.synth.camera.observe`) on the world without them: boxes, true depth, labels and
the occlusions between boxes are those of the world, not of an edited annotation. The world's
counterfactual ego action follows the episode's rule (docs/mini_road.md, "Counterfactual
scenes"): without its causes a stop is the cruise it interrupted, a turn is still the route's
turn, and removing decoys or background agents changes nothing.
"""

from __future__ import annotations

import copy
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from sglib.core.errors import InputError
from sglib.synth.camera import Observation, observe
from sglib.synth.params import MOV, MOVLFT, MOVRHT, OVTAK, TURLFT, TURRHT
from sglib.synth.world import Track, World

KINDS = ("causes", "decoys", "background")
#: Episode types of a cue (what :func:`episode_type` tells apart).
EPISODES = (
    "stop_light",
    "stop_yield",
    "stop_queue",
    "stop_zebra",
    "stop_before_turn",
    "stop_none",
    "turn",
    "bypass",
    "overtake",
)
SAME = "same"
#: The world's action at a label frame inside an episode's action once all its causes are removed
#: (docs/mini_road.md, "Counterfactual scenes"): the cruise (``MOV``), the same action (``SAME``: the
#: causes are cues of the road), or undefined (None). On the approach (``MOV`` frames) every episode stays MOV.
RULES = {
    "stop_light": MOV,
    "stop_yield": MOV,
    "stop_queue": MOV,
    "stop_zebra": MOV,
    "stop_before_turn": None,
    "turn": SAME,
    "bypass": MOV,
    "overtake": MOV,
}
TURN_AFTER = 12  # a turn starts 4-11 frames after the stop before it (sglib.synth.junctions)
MARGIN = 3  # frames of track kept either side of a clip: the camera's rates are exact inside it


@dataclass(frozen=True)
class Intervention:
    """One window of a video with some tracks removed; frames 0-based, actions as class indices."""

    kind: str  # one of KINDS
    frames: tuple[int, ...]  # the window's input frames
    label_frame: int  # the frame whose ego action the window predicts
    removed: tuple[int, ...]  # track indices into World.tracks
    removed_boxes: int  # their boxes in the input frames
    episode: str | None  # episode type of the cue that owns the label frame (None: cruising)
    factual: int  # the world's ego action at the label frame
    action: int | None  # the world's counterfactual action there (None: undefined)


def episode_type(world: World, cue: tuple[int, int, list[int]]) -> str:
    """The episode type (:data:`EPISODES`) of one of ``world.cues``, from its action and causal agents."""
    _, end, tracks = cue
    action = int(world.label[min(max(end, 1), world.n) - 1])
    if action in (TURLFT, TURRHT):
        return "turn"
    if action in (MOVRHT, MOVLFT):
        return "bypass"
    if action == OVTAK:
        return "overtake"
    agents = [world.tracks[i] for i in tracks]
    if not agents:
        return "stop_none"
    if np.isin(world.label[end : end + TURN_AFTER], (TURLFT, TURRHT)).any():
        return "stop_before_turn"
    if any(t.agent == "TL" for t in agents):
        return "stop_light"
    if any(not np.isnan(t.s0) for t in agents):  # cross traffic or the oncoming stream of a junction
        return "stop_yield"
    return "stop_zebra" if all(t.agent == "Ped" for t in agents) else "stop_queue"


def cue_owner(world: World) -> np.ndarray:
    """Per frame, the index of the cue that owns it (the earliest-ending interval, as in causes.json), or -1."""
    owner = np.full(world.n, -1)
    for k in sorted(range(len(world.cues)), key=lambda k: -world.cues[k][1]):
        start, end, _ = world.cues[k]
        owner[max(start, 0) : max(end, 0)] = k
    return owner


def counterfactual_action(world: World, owner: np.ndarray, t: int, removed) -> int | None:
    """The world's ego action at frame ``t`` without the tracks ``removed`` (None: undefined).

    Removing none of the causes of the episode that owns ``t`` changes nothing, nor does any
    removal on an ``AV-Mov`` frame or from a turn; otherwise removing all of them applies the
    episode's :data:`RULES` and removing only some is undefined.
    """
    factual = int(world.label[t])
    k = int(owner[t])
    causes = set(world.cues[k][2]) if k >= 0 else set()
    hit = causes & set(removed)
    if not hit or factual == MOV:
        return factual
    rule = RULES[episode_type(world, world.cues[k])]
    if rule == SAME:
        return factual
    return rule if hit == causes else None


def plan_interventions(
    world: World,
    obs: Observation,
    annotated: np.ndarray,
    downsample: int = 5,
    seq_len: int = 5,
    stride: int | None = None,
) -> list[Intervention]:
    """Every intervention of every window of a video (windows as :func:`sglib.data.windows.make_windows`).

    Per window: its owner's causes, its decoys and its most-seen background agent, each only
    where it has a box in the input frames. Windows must not overlap (``stride >= seq_len``).
    """
    stride = seq_len if stride is None else stride
    if stride < seq_len:
        raise InputError(f"counterfactual windows must not overlap: stride {stride} < seq_len {seq_len}")
    kept = np.arange(0, world.n, downsample)
    owner = cue_owner(world)
    causal = {i for _, _, tracks in world.cues for i in tracks}
    decoys = set(world.decoy_tracks)
    rows = np.searchsorted(obs.frame, np.arange(world.n + 1))
    out = []
    for first in range(0, len(kept) - seq_len, stride):
        frames, label = kept[first : first + seq_len], int(kept[first + seq_len])
        if not (annotated[frames].all() and annotated[label]):
            continue
        seen = Counter(int(i) for t in frames for i in obs.track[rows[t] : rows[t + 1]])
        k = int(owner[label])
        background = sorted((i for i in seen if i not in causal and i not in decoys), key=lambda i: (-seen[i], i))
        groups = {"causes": world.cues[k][2] if k >= 0 else [], "decoys": sorted(decoys), "background": background[:1]}
        episode = episode_type(world, world.cues[k]) if k >= 0 else None
        for kind, tracks in groups.items():
            boxes = sum(seen[i] for i in tracks)
            if boxes:
                removed = tuple(sorted(i for i in tracks if _present(world.tracks[i], frames[0], label)))
                action = counterfactual_action(world, owner, label, tracks)
                out.append(
                    Intervention(
                        kind,
                        tuple(int(t) for t in frames),
                        label,
                        removed,
                        boxes,
                        episode,
                        int(world.label[label]),
                        action,
                    )
                )
    return out


def _present(track: Track, lo: int, hi: int) -> bool:
    return track.t0 < hi and track.t1 > lo


def _cut(track: Track, lo: int, hi: int) -> Track:
    """The part of a track over frames [lo, hi) (at least 2 frames of it)."""
    a, b = max(lo, track.t0) - track.t0, min(hi, track.t1) - track.t0

    def part(x):
        return x[a:b] if isinstance(x, np.ndarray) else x

    return replace(
        track,
        t0=track.t0 + a,
        s=track.s[a:b],
        d=track.d[a:b],
        flags=part(track.flags),
        loc=part(track.loc),
        wait=part(track.wait),
    )


def observe_clip(world: World, lo: int, hi: int, removed=()) -> Observation:
    """What the camera annotates in frames [lo, hi) of the world without the tracks ``removed``.

    Tracks keep their indices into ``world.tracks``; with nothing removed the rows equal
    :func:`observe`'s rows of those frames (the tracks are cut :data:`MARGIN` frames wider).
    """
    a, b, gone = lo - MARGIN, hi + MARGIN, set(removed)
    keep = [i for i, t in enumerate(world.tracks) if i not in gone and min(b, t.t1) - max(a, t.t0) >= 2]
    clip = copy.copy(world)
    clip.tracks = [_cut(world.tracks[i], a, b) for i in keep]
    ints = np.zeros(0, np.int64)
    nothing = Observation(ints, ints, np.zeros((0, 4)), np.zeros(0), ints, ints, np.zeros(0))
    if not keep:  # every track of the clip removed: the camera sees an empty road
        return nothing
    try:
        obs = observe(clip)
    except (ValueError, IndexError):  # observe() needs a box in view (camera._covered)
        return nothing
    inside = (obs.frame >= lo) & (obs.frame < hi)
    fields = {name: getattr(obs, name)[inside] for name in Observation.__dataclass_fields__}
    return Observation(**{**fields, "track": np.asarray(keep, np.int64)[fields["track"]]})
