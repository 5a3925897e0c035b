"""Difficulty levels of mini-ROAD (``synth_level``; docs/mini_road.md, "Difficulty").

Level 0 is the world as it is; levels 1 and 2 add, monotonically in the level
(:data:`sglib.synth.params.HIDDEN_CUES` and siblings):

- **reaction jitter**: the causal tracks of each episode are moved earlier in time by
  U(0, :data:`REACTION_JITTER_S`) s (lights change, leads brake, pedestrians step out
  earlier), so the ego reacts later and less predictably after its cue;
- **more decoys**: extra decoy scenes at :data:`DECOY_RATE` - 1 times the base rate
  (:meth:`sglib.synth.decoys.Decoys._extra_decoys`);
- **fewer visible cues**: a share :data:`HIDDEN_CUES` of the causal tracks is never annotated
  (no box, no depth, not in causes.json);
- **boundary noise**: every ego-label boundary the annotator wrote moves again by a Gaussian
  shift (:data:`BOUNDARY_JITTER`).

Each mechanism draws from its own stream ``default_rng([seed, video, 7919, mechanism])``, the
same at every level (the draws are scaled by the level), so levels are coupled: what level 1
hides, level 2 hides too. At level 0 nothing here runs and the video's own stream is untouched.
"""

from __future__ import annotations

import numpy as np

from sglib.core.errors import InputError
from sglib.synth.camera import Observation
from sglib.synth.params import BOUNDARY_JITTER, FPS, HIDDEN_CUES, LEVELS, REACTION_JITTER_S

JITTER, DECOYS, HIDE, BOUNDARIES = range(4)  # the mechanisms' stream ids


def check_level(level) -> int:
    if type(level) is not int or not 0 <= level < LEVELS:
        raise InputError(f"synth level must be an integer in 0..{LEVELS - 1}, got {level!r}")
    return level


def stream(job: dict, mechanism: int) -> np.random.Generator:
    """The random stream of one mechanism for one video (independent of the video's own)."""
    return np.random.default_rng([job["seed"][0], job["index"], 7919, mechanism])


def jitter_cues(world, level: int, rng: np.random.Generator) -> None:
    """Move each episode's causal tracks earlier by U(0, REACTION_JITTER_S[level]) s (not before frame 0)."""
    u = rng.random(len(world.cues))
    moved: dict[int, int] = {}
    for k, (start, end, tracks) in enumerate(world.cues):
        delta = int(round(u[k] * REACTION_JITTER_S[level] * FPS))
        first = min((world.tracks[i].t0 for i in tracks), default=None)
        for i in tracks:
            if i not in moved:
                moved[i] = min(delta, world.tracks[i].t0)
                world.tracks[i].t0 -= moved[i]
        if first is not None and start == first:  # the interval began with its first track: it moves too
            world.cues[k] = (min(world.tracks[i].t0 for i in tracks), end, tracks)


def hide_cues(world, obs: Observation, level: int, rng: np.random.Generator) -> Observation:
    """``obs`` without the boxes of a share HIDDEN_CUES[level] of the causal tracks."""
    u = rng.random(len(world.tracks))
    causal = np.zeros(len(world.tracks), bool)
    for _, _, tracks in world.cues:
        causal[list(tracks)] = True
    hidden = causal & (u < HIDDEN_CUES[level])
    keep = ~hidden[obs.track]
    return Observation(**{name: getattr(obs, name)[keep] for name in Observation.__dataclass_fields__})


def shift_boundaries(labels: np.ndarray, level: int, rng: np.random.Generator) -> np.ndarray:
    """The annotator's ego labels with every boundary moved again by N(0, sd) frames (at most
    ``max`` and a third of either neighbouring run)."""
    sd, most = BOUNDARY_JITTER[level]
    out = labels.copy()
    cuts = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    edges = np.concatenate([[0], cuts, [len(labels)]])
    z = rng.standard_normal(len(cuts))
    for i, t in enumerate(cuts):
        limit = min(most, (t - edges[i]) // 3, (edges[i + 2] - t) // 3)
        shift = int(np.clip(round(z[i] * sd), -limit, limit))
        if shift > 0:
            out[t : t + shift] = labels[t - 1]
        elif shift < 0:
            out[t + shift : t] = labels[t]
    return out
