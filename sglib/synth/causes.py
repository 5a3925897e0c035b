"""Ground-truth causes of the ego's actions: the sidecar ``causes.json`` of a mini-ROAD build.

For every annotated frame of every video, the ids of that frame's boxes (as in
``road_trainval_v1.0.json``) that cause the ego's current or upcoming action, and the ids of
its decoy boxes (agents that look like a cue but do not make the ego act)::

    {video: {frame_key: {"causes": [box ids], "decoys": [box ids], "action": name}}}

``action`` (the av_action label of the ego action those causes drive) is present exactly on
the frames of a cue interval. Each episode records its causal tracks and a cue interval, from the first frame of any of
them to the end of its action (:meth:`sglib.synth.world.World.cue`); where intervals overlap,
the action that ends first owns the frame. A frame lists the causal agents of its interval
that have a box in it, and every decoy that has one; cruising frames and stops with no
visible cause have no causes. The rules per episode type are in docs/mini_road.md.
Real ROAD has no such file: :func:`load_causes` returns None there.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sglib.core.atomic import atomic_path
from sglib.core.errors import InputError
from sglib.synth import vocab as V
from sglib.synth.annotations import box_id
from sglib.synth.camera import Observation
from sglib.synth.world import World

CAUSES_FILE = "causes.json"
KINDS = ("causes", "decoys")
ACTION = "action"
#: Version of the sidecar's content (2: entries name the action their causes drive); a
#: mini-ROAD build recording another version gets its sidecar rewritten (sglib.synth.build).
CAUSES_VERSION = 2


def frame_causes(world: World, obs: Observation, annotated: np.ndarray) -> dict[str, dict]:
    """{frame key: {"causes": [box ids], "decoys": [box ids], "action": name}} for every
    annotated frame of a video; ``action``, on the frames of a cue interval only, is the true
    ego action in the interval's last frame (the action the cue ends with)."""
    owner = np.full(world.n, -1)
    for k in sorted(range(len(world.cues)), key=lambda k: -world.cues[k][1]):  # the earliest end wins
        start, end, _ = world.cues[k]
        owner[max(start, 0) : max(end, 0)] = k
    causal = [set(tracks) for _, _, tracks in world.cues]
    actions = [V.AV_ACTION_LABELS[int(world.label[min(max(end, 1), world.n) - 1])] for _, end, _ in world.cues]
    decoys = set(world.decoy_tracks)
    rows = np.searchsorted(obs.frame, np.arange(world.n + 1))
    out = {}
    for t in np.flatnonzero(annotated):
        cause = causal[owner[t]] if owner[t] >= 0 else set()
        tracks = obs.track[rows[t] : rows[t + 1]].tolist()
        entry = {
            "causes": [box_id(i) for i in tracks if i in cause],
            "decoys": [box_id(i) for i in tracks if i in decoys],
        }
        if owner[t] >= 0:
            entry[ACTION] = actions[owner[t]]
        out[str(t + 1)] = entry
    return out


def write_causes(root, videos: list[tuple[str, str]]) -> Path:
    """Write ``root``/causes.json atomically from (video name, its frames as compact JSON text)."""
    path = Path(root) / CAUSES_FILE
    with atomic_path(path) as tmp:
        tmp.write_text("{" + ",".join(f"{json.dumps(name)}:{text}" for name, text in videos) + "}", encoding="utf-8")
    return path


def load_causes(root) -> dict | None:
    """The causes sidecar of a dataset root, or None when it has none (real ROAD).

    Raises :class:`InputError` naming the file when it is not valid JSON of the documented shape.
    """
    path = Path(root) / CAUSES_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not a readable JSON file ({exc})") from None
    problem = _shape_problem(data)
    if problem:
        raise InputError(f"{path}: {problem}")
    return data


def _shape_problem(data) -> str | None:
    if not isinstance(data, dict):
        return "expected an object {video: {frame: {causes, decoys}}}"
    for video, frames in data.items():
        if not isinstance(frames, dict):
            return f"video {video!r}: expected an object of frames"
        for key, entry in frames.items():
            where = f"video {video!r}, frame {key!r}"
            if not key.isdigit() or key.startswith("0"):
                return f"{where}: frame keys are frame numbers from '1'"
            if not isinstance(entry, dict) or not set(KINDS) <= set(entry) <= {*KINDS, ACTION}:
                return f"{where}: expected the keys 'causes' and 'decoys' (and optionally 'action')"
            if not isinstance(entry.get(ACTION, ""), str):
                return f"{where}: 'action' must be an action name (a string)"
            if not all(
                isinstance(entry[kind], list) and all(isinstance(i, str) for i in entry[kind]) for kind in KINDS
            ):
                return f"{where}: 'causes' and 'decoys' must be lists of box ids (strings)"
            both = set(entry["causes"]) & set(entry["decoys"])
            if both:
                return f"{where}: box {sorted(both)[0]!r} is both a cause and a decoy"
    return None


def window_causes(causes: dict, video: str, frames, action: str | None = None) -> dict[str, list[str]]:
    """Causes and decoys of a window: the union over its frame keys, in order of first appearance.

    With ``action`` (an action name), causes come only from the frames whose causes drive that
    action (their entry's ``action``); decoys from every frame. Frames without an entry (not
    annotated) add nothing; an unknown video is an InputError.
    """
    if video not in causes:
        raise InputError(f"{CAUSES_FILE}: no video {video!r}")
    per_frame = causes[video]
    union: dict[str, dict[str, None]] = {kind: {} for kind in KINDS}
    for key in frames:
        entry = per_frame.get(str(key))
        if entry:
            if action is None or entry.get(ACTION) == action:
                union["causes"].update(dict.fromkeys(entry["causes"]))
            union["decoys"].update(dict.fromkeys(entry["decoys"]))
    return {kind: list(ids) for kind, ids in union.items()}
