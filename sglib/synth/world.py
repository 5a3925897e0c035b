"""One mini-ROAD video: the ego's script and the scene that causes it.

The ego drives a road given in route coordinates: arc length ``s`` along the ego's path and
lateral offset ``d``, positive to the right (UK layout, traffic keeps left):

    d: -7.0 LftPav -3.25 OutgoCycLane -1.75 VehLane 1.75 IncomLane 5.25 IncomCycLane 6.75 RhtPav 10.5

A video is a sequence of *episodes* separated by cruising: a stop at a red light, behind a
braking lead vehicle, for pedestrians on a zebra or for nothing visible; a turn at a
junction (after a stop or not); going round a stopped vehicle (MovRht/MovLft); overtaking a
slow one. Each episode first writes the ego's true action, speed cap, curvature and lateral
offset; once the ego's path is integrated it places the agents that cause the action, timed
before it (the cue) with varying reaction delays. Background agents (pedestrians, oncoming
and same-way traffic) and decoys (scenes that look like a cue but are not followed by the
action) fill every stretch. Every agent is a :class:`Track` of route coordinates;
:mod:`sglib.synth.camera` turns tracks into boxes, depths and labels.

The episodes live in their own modules, mixed into :class:`World`: junctions (lights, giving
way, turns) in :mod:`sglib.synth.junctions`, queues, zebras and uncaused stops in
:mod:`sglib.synth.stops`, going round and overtaking in :mod:`sglib.synth.manoeuvres`;
background traffic in :mod:`sglib.synth.background`, decoys in :mod:`sglib.synth.decoys`;
the constants in :mod:`sglib.synth.params`. Each episode also records the tracks that cause
its action (:meth:`World.cue`) and the decoys are kept apart, for :mod:`sglib.synth.causes`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sglib.synth.background import BackgroundTraffic
from sglib.synth.decoys import Decoys
from sglib.synth.junctions import JunctionEpisodes
from sglib.synth.manoeuvres import Manoeuvres
from sglib.synth.params import (
    A_ACC,
    A_DEC,
    AMBER,
    BYPASS_HOLD_M,
    BYPASS_PRE,
    CREEP_MAX,
    EXIT,
    FPS,
    GREEN,
    GRID_DS,
    MOV,
    OVERTAKE_PRE,
    PRE,
    RED,
    STOP,
)
from sglib.synth.stops import StopEpisodes


@dataclass
class Track:
    """One agent over frames ``t0 .. t0 + len(s) - 1``, in route coordinates.

    With ``s0`` set the agent lives in the straight tangent frame of the route at ``s0``
    (cross traffic, lights, junction corners); otherwise it follows the road.
    """

    agent: str
    t0: int
    s: np.ndarray
    d: np.ndarray
    s0: float = np.nan
    flags: np.ndarray | int = 0  # action bits added to the labels derived from motion
    loc: np.ndarray | int | None = None  # location bits; None: from the lane band and junctions
    heading: float = 0.0  # body heading relative to the route while standing, rad
    motion: bool = True  # derive MovAway/MovTow/Stop/...; False for lights
    wait: np.ndarray | bool = False  # standing means Wait2X, not Stop
    cross: str = "Mov"  # label of sideways walking: "XingFm" (XingFmLft/Rht), "Xing" or "Mov"
    elev: float = 0.0  # height of the body's bottom above the road, m

    @property
    def t1(self) -> int:
        return self.t0 + len(self.s)


def episode_frames(e: dict, v0: float) -> int:
    """Frames an episode occupies: an upper bound of its actions plus approach and exit."""
    brake = int(np.ceil(v0 * 1.2 / A_DEC[0] * FPS))
    kind = e["kind"]
    if kind == "junction":
        return PRE + brake + e.get("stop", 0) + (12 + e["turn_len"] if e.get("turn") else 0) + EXIT
    if kind in ("lead", "ped", "none"):
        return PRE + brake + e["stop"] + EXIT + (CREEP_MAX if kind == "lead" else 0)
    if kind == "bypass":
        return BYPASS_PRE + 36 + e["len1"] + int(np.ceil(BYPASS_HOLD_M / 5.5 * FPS)) + e["len2"] + EXIT
    if kind == "overtake":
        return OVERTAKE_PRE + 48 + e["len"] + EXIT
    raise ValueError(f"unknown episode kind {kind!r}")


class World(JunctionEpisodes, StopEpisodes, Manoeuvres, BackgroundTraffic, Decoys):
    """Simulate one video of ``numf`` frames from its episode list (see the module docstring).

    ``force`` names agent classes that must appear at least once (as oncoming traffic).
    ``record``: keep the ground-truth causes (``cues``) and ``decoy_tracks`` (no random draws,
    :mod:`sglib.synth.causes` turns them into per-frame box ids).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        numf: int,
        episodes: list[dict],
        v0: float,
        force: tuple[str, ...] = (),
        record: bool = True,
    ):
        self.rng, self.n, self.v0, self.record = rng, numf, v0, record
        self.episodes, self.force = episodes, force
        self.label = np.full(numf, MOV, np.int8)  # the true ego action
        self.cap = np.full(numf, np.inf)  # speed caps written by the episodes
        self.lat = np.zeros(numf)  # ego offset from its lane centre, m
        self.reserved = np.zeros(numf, bool)  # the ego lane ahead is used by an episode
        self.cruise = np.ones(numf, bool)  # frames outside every episode
        self.arcs: list[tuple[int, int, float]] = []  # (first frame, end frame, signed angle)
        self.placements = []
        self.tracks: list[Track] = []
        self.junctions: list[tuple[float, float]] = []  # (s_lo, s_hi) of junction areas
        self.inner_arcs: list[tuple[float, float, float, float]] = []  # (s_lo, s_hi, side, radius) of bends
        self.dual: list[tuple[int, int]] = []  # frame spans where the right lane is a second outgoing lane
        self.cues: list[tuple[int, int, list[int]]] = []  # (first frame, end frame, causal tracks) per action
        self.decoy_tracks: list[int] = []  # indices of the decoys' tracks
        self.extra_decoys: tuple | None = None  # (rate, rng) of the difficulty levels' extra decoys

    def simulate(self) -> World:
        self._layout()
        t = np.arange(self.n)
        r = self.rng
        wave = sum(
            a * np.sin(2 * np.pi * t / (FPS * p) + ph)
            for a, p, ph in zip(r.uniform(0.03, 0.08, 3), r.uniform(20, 120, 3), r.uniform(0, 6.3, 3))
        )
        self.v_nom = self.v0 * (1 + wave)
        self.v = np.clip(np.minimum(self.v_nom, self.cap), 0.0, None)
        self._integrate()
        for place in self.placements:
            place()
        self._background()
        return self

    # ------------------------------------------------------------------ the ego's script
    def _layout(self) -> None:
        """Episodes in random order with cruise gaps between them (a Dirichlet split of the rest)."""
        specs = [self.episodes[i] for i in self.rng.permutation(len(self.episodes))]
        lengths = [episode_frames(e, self.v0) for e in specs]
        spare = self.n - sum(lengths)
        if spare < 0:
            raise ValueError(f"episodes need {sum(lengths)} frames, the video has {self.n}")
        gaps = np.floor(self.rng.dirichlet(np.full(len(specs) + 1, 2.0)) * spare).astype(int)
        t = int(gaps[0])
        for spec, length, gap in zip(specs, lengths, gaps[1:]):
            getattr(self, "_ep_" + spec["kind"])(t, spec)
            self.cruise[t : t + length] = False
            self.reserved[max(0, t - 10 * FPS) : t + length] = True
            t += length + int(gap)

    def _ramp(self, t_at: int, v_at: float, a: float, after: bool = False) -> None:
        """Cap the speed on a ramp through ``v_at`` at frame ``t_at`` with acceleration ``a``."""
        t = np.arange(self.n)
        side = t >= t_at if after else t < t_at
        ramp = v_at + a * np.abs(t - t_at) / FPS
        self.cap = np.where(side, np.minimum(self.cap, ramp), self.cap)

    def _stop(self, t_s: int, t_go: int) -> float:
        """Brake to a standstill at ``t_s``, wait, pull away at ``t_go``; returns the braking rate."""
        a_dec = self.rng.uniform(*A_DEC)
        self._ramp(t_s, 0.0, a_dec)
        self.cap[t_s:t_go] = 0.0
        self._ramp(t_go, 0.0, self.rng.uniform(*A_ACC), after=True)
        self.label[t_s:t_go] = STOP
        return a_dec

    def _brake_frames(self) -> int:
        return int(np.ceil(self.v0 * 1.2 / A_DEC[0] * FPS))

    # ------------------------------------------------------------------ geometry
    def _integrate(self) -> None:
        """Ego arc length per frame, the route (heading over s) and the camera pose per frame."""
        v = self.v
        kappa = np.zeros(self.n)
        for t_a0, t_a1, angle in self.arcs:
            shape = np.sin(np.pi * (np.arange(t_a1 - t_a0) + 0.5) / (t_a1 - t_a0)) ** 2
            travel = (shape * v[t_a0:t_a1]).sum() / FPS
            kappa[t_a0:t_a1] = angle * shape / max(travel, 1e-3)
        ds = v / FPS
        self.s = np.concatenate([[0.0], np.cumsum(ds)[:-1]])
        psi = np.concatenate([[0.0], np.cumsum(kappa * ds)[:-1]])
        s_unique, first = np.unique(self.s, return_index=True)
        self.grid = np.arange(-250.0, self.s[-1] + 350.0, GRID_DS)
        heading = np.interp(self.grid, s_unique, psi[first])
        px, pz = np.cumsum(np.sin(heading)) * GRID_DS, np.cumsum(np.cos(heading)) * GRID_DS
        i0 = int(np.searchsorted(self.grid, 0.0))
        self.route = np.stack([px - px[i0], pz - pz[i0], heading])
        for t_a0, t_a1, angle in self.arcs:
            radius = (self.s[t_a1 - 1] - self.s[t_a0]) / 2 / abs(angle)  # tightest, at the arc's middle
            self.inner_arcs.append((self.s[t_a0] - 6.0, self.s[t_a1 - 1] + 6.0, np.sign(angle), radius))
        ex, ez, eh = self.at(self.s)
        self.ego_xz = np.stack([ex + self.lat * np.cos(eh), ez - self.lat * np.sin(eh)], axis=1)
        self.cam_psi = eh + np.arctan2(np.gradient(self.lat) * FPS, np.maximum(v, 1.0))
        self.ego_lane = (self.lat > 1.75).astype(np.int8)  # 1: the ego is in the incoming lane

    def at(self, s):
        """Route point x, z and heading at arc length ``s``."""
        return tuple(np.interp(s, self.grid, row) for row in self.route)

    def s_ego(self, t) -> np.ndarray:
        """Ego arc length at frames ``t``, extrapolated at constant speed outside the video."""
        t = np.asarray(t)
        inside = self.s[np.clip(t, 0, self.n - 1)]
        return (
            inside
            + np.where(t > self.n - 1, (t - self.n + 1) * self.v[-1] / FPS, 0.0)
            + np.where(t < 0, t * self.v[0] / FPS, 0.0)
        )

    def frames_near(self, s_obj: float, behind: float = 8.0, ahead: float = 70.0) -> tuple[int, int]:
        """Frames while the ego is between ``ahead`` m before and ``behind`` m past ``s_obj``."""
        t0 = int(np.searchsorted(self.s, s_obj - ahead))
        t1 = int(np.searchsorted(self.s, s_obj + behind, side="right"))
        return t0, max(t1, t0 + 1)

    # ------------------------------------------------------------------ agents
    def add(self, agent: str, t0: int, t1: int, s, d, **kw) -> None:
        """Add a track over frames [t0, t1), cut to the video.

        ``s``, ``d`` and the per-frame fields (flags, loc, wait) are scalars or arrays over
        [t0, t1).
        """
        lo, hi = max(t0, 0), min(t1, self.n)
        if hi - lo < 2:
            return
        cut = slice(lo - t0, hi - t0)

        def per_frame(x, dtype):
            x = np.asarray(x, dtype=dtype)
            return x.item() if x.ndim == 0 else x[cut].copy()

        for key, dtype in (("flags", np.int64), ("loc", np.int64), ("wait", bool)):
            if kw.get(key) is not None:
                kw[key] = per_frame(kw[key], dtype)
        shape = (t1 - t0,)
        s = np.broadcast_to(np.asarray(s, float), shape)[cut].copy()
        d = np.broadcast_to(np.asarray(d, float), shape)[cut].copy()
        if np.isnan(kw.get("s0", np.nan)) and self._folds(s, d):
            return
        self.tracks.append(Track(agent, lo, s, d, **kw))

    def since(self, n0: int) -> list[int]:
        """Indices of the tracks added after the first ``n0``."""
        return list(range(n0, len(self.tracks)))

    def cue(self, t_from: int, t_end: int, tracks: list[int], not_before: int = 0) -> None:
        """Record ``tracks`` as the causes of the ego action that ends at frame ``t_end``.

        The cue interval runs from the first frame of any of them (``t_from`` if earlier or if
        there are none) to ``t_end``, but not from before ``not_before``. Consumes no random draws.
        """
        if self.record:
            start = min([t_from] + [self.tracks[i].t0 for i in tracks])
            self.cues.append((max(start, not_before), t_end, list(tracks)))

    def _folds(self, s: np.ndarray, d: np.ndarray) -> bool:
        """Whether a road-following track passes the inside of a bend closer than its radius allows."""
        return any(
            ((s > lo) & (s < hi) & (np.sign(d) == side) & (np.abs(d) > 0.8 * radius)).any()
            for lo, hi, side, radius in self.inner_arcs
        )

    def phases(self, t_amber: int, t_green: int) -> np.ndarray:
        """Light phase per frame: green, amber for 3 s from ``t_amber``, red until ``t_green``."""
        t = np.arange(self.n)
        phase = np.full(self.n, GREEN, np.int8)
        phase[(t >= t_amber) & (t < t_green)] = RED
        phase[(t >= t_amber) & (t < min(t_amber + 3 * FPS, t_green))] = AMBER
        return phase
