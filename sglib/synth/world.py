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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sglib.synth.vocab import ACTION_BIT as A
from sglib.synth.vocab import LOC_BIT as L

FPS = 12
STOP, MOV, TURRHT, TURLFT, MOVRHT, MOVLFT, OVTAK = range(7)

#: Body (width, length, height) in metres.
BODY = {"Ped": (0.6, 0.5, 1.75), "Car": (1.8, 4.4, 1.5), "Cyc": (0.6, 1.8, 1.75), "Mobike": (0.8, 2.1, 1.5),
        "MedVeh": (2.0, 5.6, 2.5), "LarVeh": (2.5, 10.0, 3.6), "Bus": (2.55, 11.0, 3.2), "EmVeh": (2.0, 5.6, 2.6),
        "TL": (0.55, 0.3, 1.1), "OthTL": (0.55, 0.3, 1.1)}
GREEN, AMBER, RED = 0, 1, 2

GRID_DS = 0.5  # route table step, m
PRE = 36  # frames of approach before braking for a stop or a turn begins
A_DEC = (1.6, 2.4)  # braking, m/s^2
A_ACC = (1.2, 1.8)
BYPASS_PRE = 72
BYPASS_HOLD_M = 16.0  # metres driven beside the obstacle between the two lateral moves
OVERTAKE_PRE = 96
EXIT = 36
CREEP_MAX = 40  # frames of creeping forward inside a queue
PED_DENSITY = 0.03  # pedestrians per metre of pavement on a plain stretch
ONCOMING_EVERY_S = 5.5
CYCLIST_EVERY_S = 30.0
AHEAD_EVERY_S = 30.0
DECOY_EVERY_S = 14.0
DUAL_P = 0.35  # chance that a long cruise has a stretch with two outgoing lanes
DECOY_KINDS = ["green", "waiting", "hazard", "busstop", "braking", "reverse", "buslane"]
DECOY_P = [0.36, 0.16, 0.12, 0.12, 0.16, 0.03, 0.05]
LEAD_AGENTS = ["Car", "MedVeh", "Bus", "LarVeh", "Mobike"]
LEAD_P = [0.7, 0.14, 0.07, 0.06, 0.03]
CROSS_AGENTS = ["Car", "MedVeh", "Bus", "LarVeh", "Cyc", "EmVeh"]
CROSS_P = [0.62, 0.14, 0.07, 0.05, 0.115, 0.005]
ONCOMING_AGENTS = ["Car", "MedVeh", "Cyc", "Bus", "LarVeh", "Mobike", "EmVeh"]
ONCOMING_P = [0.55, 0.12, 0.15, 0.06, 0.05, 0.06, 0.01]
ONCOMING_SPEED = {"Cyc": (3.5, 6.0), "Bus": (6.0, 9.0), "LarVeh": (6.0, 10.0), "EmVeh": (10.0, 14.0)}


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


def smoothstep(n: int) -> np.ndarray:
    x = (np.arange(n) + 0.5) / max(n, 1)
    return x * x * (3 - 2 * x)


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


class World:
    """Simulate one video of ``numf`` frames from its episode list (see the module docstring).

    ``force`` names agent classes that must appear at least once (as oncoming traffic).
    """

    def __init__(self, rng: np.random.Generator, numf: int, episodes: list[dict], v0: float,
                 force: tuple[str, ...] = ()):
        self.rng, self.n, self.v0 = rng, numf, v0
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

    def simulate(self) -> World:
        self._layout()
        t = np.arange(self.n)
        r = self.rng
        wave = sum(a * np.sin(2 * np.pi * t / (FPS * p) + ph)
                   for a, p, ph in zip(r.uniform(0.03, 0.08, 3), r.uniform(20, 120, 3), r.uniform(0, 6.3, 3)))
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
            self.cruise[t:t + length] = False
            self.reserved[max(0, t - 10 * FPS):t + length] = True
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

    def _ep_junction(self, t0: int, e: dict) -> None:
        """A junction: an optional stop (red light, giving way), then an optional turn."""
        r = self.rng
        turn, n_turn, stop = e.get("turn"), e.get("turn_len", 0), e.get("stop", 0)
        t_s = t_go = None
        a_dec = r.uniform(*A_DEC)
        if stop:
            t_s = t0 + PRE + self._brake_frames()
            t_go = t_s + stop
            a_dec = self._stop(t_s, t_go)
            t_a0 = t_go + int(r.integers(4, 12))
        else:
            t_a0 = t0 + PRE + self._brake_frames()
        t_a1 = None
        if turn:
            v_turn = float(np.clip(max(r.uniform(3.5, 5.5), 17.0 * FPS / n_turn * 1.1), 0, 7.0))
            if not stop:
                self._ramp(t_a0, v_turn, a_dec)
            t_a1 = t_a0 + n_turn
            self.cap[t_a0:t_a1] = np.minimum(self.cap[t_a0:t_a1], v_turn)
            self._ramp(t_a1, v_turn, r.uniform(*A_ACC), after=True)
            self.arcs.append((t_a0, t_a1, (1.0 if turn == "R" else -1.0) * r.uniform(1.3, 1.8)))
            self.label[t_a0:t_a1] = TURRHT if turn == "R" else TURLFT
        self.placements.append(lambda: self._place_junction(e, t_s, t_go, t_a0, t_a1, a_dec))

    def _ep_lead(self, t0: int, e: dict) -> None:
        """Queue behind a lead vehicle; in long queues both creep forward once in the middle."""
        r = self.rng
        stop = e["stop"]
        creep = int(r.integers(24, CREEP_MAX)) if stop >= 10 * FPS and r.random() < 0.6 else 0
        t_s = t0 + PRE + self._brake_frames()
        t_go = t_s + stop + creep
        self._stop(t_s, t_go)
        if creep:
            tc = t_s + int(r.integers(3 * FPS, stop - 3 * FPS))
            k = np.arange(creep)
            self.cap[tc:tc + creep] = np.minimum(np.minimum(k + 1, creep - k) / FPS, 1.8)
            self.label[tc:tc + creep] = MOV
        self.placements.append(lambda: self._place_lead_stop(t0, t_go))

    def _ep_ped(self, t0: int, e: dict) -> None:
        """A stop at a zebra crossing while pedestrians cross."""
        t_s = t0 + PRE + self._brake_frames()
        t_go = t_s + e["stop"]
        a_dec = self._stop(t_s, t_go)
        self.placements.append(lambda: self._place_crossing(t_s, t_go, a_dec))

    def _ep_none(self, t0: int, e: dict) -> None:
        """A stop with no visible cause (a give-way line, something not annotated)."""
        t_s = t0 + PRE + self._brake_frames()
        self._stop(t_s, t_s + e["stop"])

    def _ep_bypass(self, t0: int, e: dict) -> None:
        """Going round a stopped vehicle: move out (``first`` side), pass it, move back in."""
        r = self.rng
        v_b = min(self.v0, r.uniform(5.5, 7.5))
        t_m1 = t0 + BYPASS_PRE + int(r.integers(0, 36))
        n1, n2 = e["len1"], e["len2"]
        hold = int(np.ceil(BYPASS_HOLD_M / v_b * FPS))
        t_m2 = t_m1 + n1 + hold
        end = t_m2 + n2
        self._ramp(t_m1 - 12, v_b, A_DEC[0])
        self.cap[t_m1 - 12:end] = np.minimum(self.cap[t_m1 - 12:end], v_b)
        self._ramp(end, v_b, A_ACC[0], after=True)
        first = e["first"]
        off = 2.9 if first == "R" else -1.9
        self.lat[t_m1:t_m1 + n1] = off * smoothstep(n1)
        self.lat[t_m1 + n1:t_m2] = off
        self.lat[t_m2:end] = off * (1 - smoothstep(n2))
        self.label[t_m1:t_m1 + n1] = MOVRHT if first == "R" else MOVLFT
        self.label[t_m2:end] = MOVLFT if first == "R" else MOVRHT
        self.placements.append(lambda: self._place_obstacle(first, t_m1 + n1 + hold // 2))

    def _ep_overtake(self, t0: int, e: dict) -> None:
        """Overtaking a slow vehicle through the incoming lane, after closing in on it."""
        n = e["len"]
        t_o0 = t0 + OVERTAKE_PRE + int(self.rng.integers(0, 48))
        t_o1 = t_o0 + n
        ramp = int(0.35 * n)
        self.lat[t_o0:t_o0 + ramp] = 3.3 * smoothstep(ramp)
        self.lat[t_o0 + ramp:t_o1 - ramp] = 3.3
        self.lat[t_o1 - ramp:t_o1] = 3.3 * (1 - smoothstep(ramp))
        self.label[t_o0:t_o1] = OVTAK
        self.placements.append(lambda: self._place_slow_vehicle(t_o0, t_o1))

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
        return inside + np.where(t > self.n - 1, (t - self.n + 1) * self.v[-1] / FPS, 0.0) + \
            np.where(t < 0, t * self.v[0] / FPS, 0.0)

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

    def _folds(self, s: np.ndarray, d: np.ndarray) -> bool:
        """Whether a road-following track passes the inside of a bend closer than its radius allows."""
        return any(((s > lo) & (s < hi) & (np.sign(d) == side) & (np.abs(d) > 0.8 * radius)).any()
                   for lo, hi, side, radius in self.inner_arcs)

    def phases(self, t_amber: int, t_green: int) -> np.ndarray:
        """Light phase per frame: green, amber for 3 s from ``t_amber``, red until ``t_green``."""
        t = np.arange(self.n)
        phase = np.full(self.n, GREEN, np.int8)
        phase[(t >= t_amber) & (t < t_green)] = RED
        phase[(t >= t_amber) & (t < min(t_amber + 3 * FPS, t_green))] = AMBER
        return phase

    def _lights(self, s_line: float, phase: np.ndarray, other: bool) -> None:
        """The ego's lights at the stop line ``s_line`` and across the junction; optionally the cross road's."""
        bits = np.array([A["Green"], A["Amber"], A["Red"]], np.int64)
        present = self.rng.random(3) < (0.9, 0.7, 0.5)
        present[0] |= not present.any()
        for (ds, d), here in zip(((0.0, -4.2), (16.0, -4.5), (16.0, 7.3)), present):
            if not here:
                continue
            t0, t1 = self.frames_near(s_line + ds, behind=2.0, ahead=60.0)
            self.add("TL", t0, t1, s_line + ds, d, s0=s_line, flags=bits[phase[t0:t1]], motion=False, elev=2.3)
        if other:
            cross_phase = np.where(phase == RED, GREEN, RED)
            t0, t1 = self.frames_near(s_line + 5.0, behind=-2.0, ahead=45.0)
            d = 8.6 if self.rng.random() < 0.6 else -5.6
            self.add("OthTL", t0, t1, s_line + 5.0, d, s0=s_line, flags=bits[cross_phase[t0:t1]], motion=False,
                     elev=2.3, heading=np.pi / 2)

    def _cross_traffic(self, s_line: float, t_from: int, t_to: int, every_s: float) -> None:
        """Vehicles crossing the junction on the cross road, passing the ego's lane between t_from and t_to."""
        r = self.rng
        t = t_from + r.exponential(every_s * FPS / 2)
        while t < t_to:
            agent = str(r.choice(CROSS_AGENTS, p=CROSS_P))
            speed = r.uniform(3.5, 5.5) if agent == "Cyc" else r.uniform(5.5, 10.5)
            sign = 1.0 if r.random() < 0.5 else -1.0  # +1: from the left, on the near lane of the cross road
            lane_s = s_line + (4.0 if sign > 0 else 8.0)
            dur = int(90.0 / speed * FPS)
            t0 = int(t) - int(45.0 / speed * FPS)
            d = -sign * 45.0 + sign * speed * np.arange(dur) / FPS
            self.add(agent, t0, t0 + dur, lane_s, d, s0=s_line, loc=L["Jun"], heading=np.pi / 2)
            t += r.exponential(every_s * FPS)

    def _place_junction(self, e: dict, t_s, t_go, t_a0: int, t_a1, a_dec: float) -> None:
        """Lights (red before a light stop, else sometimes green), cross traffic, leads and people."""
        r = self.rng
        cause, turn = e.get("cause"), e.get("turn")
        t_arrive = t_a0 if t_s is None else t_s
        s_line = self.s[t_arrive] + (r.uniform(1.5, 3.0) if t_s is not None else 1.0)
        self.junctions.append((s_line - 3.0, s_line + 14.0))
        t_dec = t_arrive - int(self.v_nom[t_arrive] / a_dec * FPS)
        if cause == "light":
            far = int(r.uniform(2, 8) * FPS) if r.random() < 0.35 else 0  # red seen from afar
            phase = self.phases(t_dec - int(r.integers(6, 24)) - far, t_go - int(r.integers(6, 36)))
            self._lights(s_line, phase, other=r.random() < 0.8)
        elif cause is None and r.random() < 0.5:
            self._lights(s_line, self.phases(self.n, self.n), other=r.random() < 0.6)
        if t_s is not None and cause in ("light", "yield"):
            self._cross_traffic(s_line, t_s, t_go - 2 * FPS, every_s=4.0 if cause == "light" else 3.0)
            if turn == "R" and cause == "yield":
                self._oncoming_stream(s_line, t_s, t_go - FPS)
        else:
            self._cross_traffic(s_line, t_arrive - 14 * FPS, t_arrive - 3 * FPS, every_s=6.0)
        if t_s is not None and cause == "light" and r.random() < 0.5:  # people cross on the red
            t = t_s + int(r.uniform(1, 6) * FPS)
            while t < t_go - 10 * FPS:
                self._crossing_ped(s_line + 0.5, t, r.random() < 0.5, r.uniform(1.0, 1.6), r.uniform(0.5, 4.0))
                t += int(r.uniform(2, 12) * FPS)
        if t_s is not None and cause == "light" and r.random() < 0.5:
            self._lead_at(t_s, t_go, turn, t_a0, t_a1)
        elif turn and r.random() < 0.4:
            self._lead_at(None, None, turn, t_a0, t_a1)
        if turn and r.random() < 0.6:  # a car waiting in the side road the ego turns into, clear of its path
            d, s = (-9.0, s_line + 3.5) if turn == "L" else (11.0, s_line + 2.0)
            t0, t1 = self.frames_near(s, behind=-3.0, ahead=50.0)
            self.add(str(r.choice(["Car", "Car", "MedVeh"])), t0, t1, s, d, s0=s_line, loc=L["Jun"],
                     heading=np.pi / 2)
        self._corner_people(s_line, t_arrive, turn)

    def _corner_people(self, s_line: float, t_arrive: int, turn) -> None:
        """Pedestrians on the junction corners (mostly on the side of a turn) and crossing the side roads.

        Nobody crosses the side road the ego turns into.
        """
        r = self.rng
        turn_side = {"L": -1.0, "R": 1.0}.get(turn, 0.0)
        for _ in range(r.poisson(2.0)):
            side = float(r.choice([-1.0, 1.0]))
            if turn:
                side = turn_side * (1.0 if r.random() < 0.7 else -1.0)
            s = s_line + (r.uniform(-3.0, 0.0) if r.random() < 0.5 else r.uniform(13.0, 17.0))  # the corners
            t0, t1 = self.frames_near(s, behind=-4.0, ahead=55.0)
            kerb = -4.6 if side < 0 else 8.0
            k = (np.arange(t0, t1) - t_arrive) / FPS
            if side != turn_side and r.random() < 0.3:  # crossing the side road, walking along the main road
                along = s + r.uniform(1.0, 1.6) * r.choice([-1.0, 1.0]) * k
                self.add("Ped", t0, t1, along, kerb + side * 1.5, s0=s_line, loc=L["xing"] | L["Jun"], cross="Xing",
                         heading=np.pi / 2)
            else:
                walk = r.uniform(0.8, 1.5) * r.choice([-1.0, 0.0, 1.0])
                self.add("Ped", t0, t1, s, kerb + side * (2.5 + np.clip(walk * k, -2.0, 12.0)), s0=s_line,
                         loc=L["Pav"], heading=np.pi / 2)

    def _lead(self, t_in: int, t_out: int, agent: str, gap: float, delta: int, flags=None) -> None:
        """A vehicle ahead in the ego lane repeating the ego's motion ``delta`` frames earlier.

        Before ``t_in`` it is farther ahead (the ego closes in); after ``t_out`` it pulls
        away. ``flags``: action bits per video frame, or None.
        """
        r = self.rng
        t = np.arange(t_in - int(r.uniform(6, 14) * FPS), t_out + int(r.uniform(10, 16) * FPS))
        s = (self.s_ego(t + delta) + gap + 0.5 * np.maximum(0.0, self.s_ego(t_in) - self.s_ego(t))
             + 0.6 * np.maximum(0.0, self.s_ego(t) - self.s_ego(t_out)))
        bits = 0 if flags is None else flags[np.clip(t, 0, self.n - 1)]
        self.add(agent, int(t[0]), int(t[-1]) + 1, s, 0.0, flags=bits)
        self.reserved[max(0, t[0]):max(0, t[-1])] = True

    def _lead_gap(self, agent: str) -> tuple[str, float]:
        return agent, BODY[agent][1] / 2 + 2.2 + self.rng.uniform(1.0, 3.0)

    def _lead_at(self, t_s, t_go, turn, t_a0: int, t_a1) -> None:
        """A lead vehicle at a junction: queued at the light, or turning the same way with its indicator on."""
        r = self.rng
        agent, gap = self._lead_gap(str(r.choice(LEAD_AGENTS, p=LEAD_P)))
        delta = int(r.integers(10, 30))
        t_in = (t_a0 if t_s is None else t_s) - 8 * FPS
        t_out = t_a1 if t_go is None else t_go
        flags = None
        if turn:
            flags = np.zeros(self.n, np.int64)
            on = max(0, t_a0 - delta - int(r.integers(24, 60)))
            flags[on:max(on, t_a1 - delta)] = A["IncatLft"] if turn == "L" else A["IncatRht"]
        self._lead(t_in, t_out, agent, gap, delta, flags)

    def _place_lead_stop(self, t0: int, t_go: int) -> None:
        agent, gap = self._lead_gap(str(self.rng.choice(LEAD_AGENTS, p=LEAD_P)))
        self._lead(t0, t_go, agent, gap, int(self.rng.integers(12, 36)))

    def _place_crossing(self, t_s: int, t_go: int, a_dec: float) -> None:
        """Pedestrians crossing a zebra in front of the ego; the first makes it brake, the last lets it go."""
        r = self.rng
        s_x = self.s[t_s] + r.uniform(3.0, 4.5)
        t_first = t_s - int(self.v_nom[t_s] / a_dec * FPS) - int(r.integers(6, 24))
        t_clear = t_go - int(r.integers(6, 30))
        starts = [t_first]
        while starts[-1] + 40 < t_clear - 7 * FPS and len(starts) < 14:
            starts.append(starts[-1] + int(r.integers(24, 72)))
        for k, t_step in enumerate(starts):
            from_left = r.random() < 0.5
            speed = r.uniform(1.0, 1.6)
            if k == len(starts) - 1:  # the last one clears the ego's lane when the ego may go
                clear = 5.8 if from_left else 9.4
                speed = float(np.clip(clear / max((t_clear - t_step) / FPS, 0.5), 0.9, 1.9))
            self._crossing_ped(s_x, t_step, from_left, speed, r.uniform(2.0, 7.0 if k == 0 else 3.0))

    def _crossing_ped(self, s_x: float, t_step: int, from_left: bool, speed: float, wait_s: float) -> None:
        """A pedestrian waiting at the kerb (Wait2X), crossing the road at ``s_x`` from ``t_step``, walking off."""
        r = self.rng
        sign = 1.0 if from_left else -1.0
        d0, d1 = (-3.4, 7.0) if from_left else (7.0, -3.4)
        cross = int(abs(d1 - d0) / speed * FPS)
        tt = np.arange(-int(wait_s * FPS), cross + int(r.uniform(1.0, 4.0) * FPS))
        d = np.where(tt < 0, d0 - sign * 0.3, np.clip(d0 + sign * speed * tt / FPS, min(d0, d1), max(d0, d1)))
        walk_off = np.where(tt >= cross, (tt - cross) * r.choice([-1.2, 1.2]) / FPS, 0.0)
        on_road = (d > -3.25) & (d < 6.75)
        kerb = L["xing"] if r.random() < 0.5 else (L["LftPav"] if from_left else L["RhtPav"])
        loc = np.where(on_road, L["xing"], np.where(tt < 0, kerb, np.where(d < 0, L["LftPav"], L["RhtPav"])))
        t0 = t_step + int(tt[0])
        self.add("Ped", t0, t0 + len(tt), s_x + r.uniform(-0.6, 0.6) + walk_off, d, loc=loc, wait=tt < 0,
                 cross="XingFm", flags=A["PushObj"] if r.random() < 0.08 else 0)

    def _place_obstacle(self, first: str, t_pass: int) -> None:
        """What the ego goes round: a hazard-lit vehicle or a bus at the kerb, or a car waiting to turn right."""
        r = self.rng
        s_obs = self.s[t_pass]
        t0, t1 = self.frames_near(s_obs, behind=8.0, ahead=70.0)
        self.reserved[t0:t1] = True
        if first == "L":
            self.add(str(r.choice(["Car", "MedVeh", "Bus"], p=[0.7, 0.2, 0.1])), t0, t1, s_obs, 0.9,
                     flags=A["IncatRht"])
            return
        agent = str(r.choice(["Car", "MedVeh", "LarVeh", "Bus"], p=[0.5, 0.25, 0.1, 0.15]))
        if agent == "Bus":
            self.add("Bus", t0, t1, s_obs, -1.4, loc=L["BusStop"])
            for _ in range(r.integers(2, 6)):
                self.add("Ped", t0, t1, s_obs + r.uniform(-5, 5), r.uniform(-5.0, -3.8), loc=L["BusStop"])
            return
        loc = int(r.choice([L["parking"], L["OutgoCycLane"], L["OutgoLane"]], p=[0.3, 0.35, 0.35]))
        self.add(agent, t0, t1, s_obs, -1.3, flags=A["HazLit"], loc=loc)

    def _place_slow_vehicle(self, t_o0: int, t_o1: int) -> None:
        """A slow vehicle ahead in the ego lane that the ego closes in on, then overtakes."""
        r = self.rng
        agent = str(r.choice(["Cyc", "LarVeh", "MedVeh", "Bus", "Mobike"], p=[0.45, 0.2, 0.15, 0.1, 0.1]))
        travel = self.s[t_o1 - 1] - self.s[t_o0]
        g_start, g_end = r.uniform(9.0, 13.0), r.uniform(7.0, 10.0)
        squeeze = min(1.0, 0.6 * travel / (g_start + g_end))
        speed = (travel - (g_start + g_end) * squeeze) / ((t_o1 - 1 - t_o0) / FPS)
        t = np.arange(int(np.searchsorted(self.s, self.s[t_o0] - 140.0)), t_o1 + 8 * FPS)
        s = self.s[t_o0] + g_start * squeeze + speed * (t - t_o0) / FPS
        gap = s - self.s_ego(t)
        # it never comes from behind the ego (a stopped ego earlier): it joins the road 12 m or more ahead
        behind = np.flatnonzero((gap < 0.0) & (t < t_o0))
        start = behind[-1] + 1 if len(behind) else 0
        ahead = np.flatnonzero((np.arange(len(t)) >= start) & (gap >= 12.0))
        start = ahead[0] if len(ahead) and t[ahead[0]] < t_o0 else start
        keep = np.flatnonzero((gap < 65.0) & (gap > -15.0) & (np.arange(len(t)) >= start))
        if len(keep):
            t, s = t[keep[0]:keep[-1] + 1], s[keep[0]:keep[-1] + 1]
            self.add(agent, int(t[0]), int(t[-1]) + 1, s, -0.9 if agent in ("Cyc", "Mobike") else 0.0)
            self.reserved[max(0, t[0]):t_o1] = True

    def _oncoming_stream(self, s_line: float, t_from: int, t_to: int) -> None:
        """Oncoming vehicles the ego gives way to before turning right (straight through the junction)."""
        r = self.rng
        t = t_from - int(r.uniform(1, 3) * FPS)
        while t < t_to - 2 * FPS:
            self._oncoming(int(t), str(r.choice(["Car", "Car", "MedVeh", "Bus"])), s0=s_line)
            t += int(r.uniform(1.5, 4.5) * FPS)

    def _oncoming(self, t_spawn: int, agent: str, flags: int = 0, s0: float = np.nan) -> None:
        r = self.rng
        speed = r.uniform(*ONCOMING_SPEED.get(agent, (7.0, 12.0)))
        d = 3.5 + r.uniform(-0.4, 0.4)
        if agent == "Cyc":
            d = 6.0 if r.random() < 0.7 else 2.6
        t = np.arange(t_spawn, t_spawn + 30 * FPS)
        s = self.s_ego(t_spawn) + r.uniform(55.0, 70.0) - speed * (t - t_spawn) / FPS
        gap = s - self.s_ego(t)
        inside = t < self.n
        if ((self.lat[np.clip(t, 0, self.n - 1)] > 1.0) & (gap > -5) & (gap < 45) & inside).any():
            return  # would meet the ego while it is in the incoming lane
        if any(ta - 6 * FPS <= t_spawn < tb for ta, tb in self.dual):
            return  # the right lane is an outgoing lane here
        last = int(np.argmax(gap < -10.0)) if (gap < -10.0).any() else len(t)
        self.add(agent, t_spawn, t_spawn + last, s[:last], d, flags=flags, s0=s0)

    # ------------------------------------------------------------------ background
    def _background(self) -> None:
        r = self.rng
        span = np.arange(-30.0, self.s[-1] + 80.0, 1.0)
        busy = 1 + 0.6 * sum(np.sin(2 * np.pi * span / p + ph) for p, ph in zip(r.uniform(150, 600, 2),
                                                                              r.uniform(0, 6.3, 2)))
        for lo, hi in self.junctions:
            busy[(span > lo - 25) & (span < hi + 10)] += 1.0
        busy = np.clip(busy, 0.02, None)  # some stretches are all but empty
        for side in (-1, 1):
            n_max = r.poisson(PED_DENSITY * busy.max() * len(span))
            cand = r.uniform(span[0], span[-1], n_max)
            for s_p in np.sort(cand[r.random(n_max) < np.interp(cand, span, busy) / busy.max()]):
                self._pavement_ped(float(s_p), side)
        self._dual_lanes()
        forced = list(self.force)
        t = r.exponential(ONCOMING_EVERY_S * FPS)
        while t < self.n:
            agent = forced.pop() if forced and r.random() < 0.2 else str(r.choice(ONCOMING_AGENTS, p=ONCOMING_P))
            flags = int(r.choice([A["IncatLft"], A["IncatRht"]])) if r.random() < 0.05 and agent != "Cyc" else 0
            self._oncoming(int(t), agent, flags)
            t += r.exponential(ONCOMING_EVERY_S * FPS)
        for agent in forced:
            self._oncoming(int(r.integers(0, self.n - 10 * FPS)), agent)
        t = r.exponential(CYCLIST_EVERY_S * FPS)
        while t < self.n:
            self._cyclist_ahead(int(t))
            t += r.exponential(CYCLIST_EVERY_S * FPS)
        t = r.exponential(AHEAD_EVERY_S * FPS)
        while t < self.n:
            self._vehicle_ahead(int(t))
            t += r.exponential(AHEAD_EVERY_S * FPS)
        self._decoys()

    def _dual_lanes(self) -> None:
        """Stretches of cruising where the right lane is a second outgoing lane, with vehicles passing the ego."""
        r = self.rng
        edges = np.flatnonzero(np.diff(np.concatenate([[0], self.cruise.astype(np.int8), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            if stop - start < 30 * FPS or r.random() > DUAL_P:
                continue
            length = int(r.uniform(20, 30) * FPS)
            ta = int(r.integers(start, stop - length + 1))
            self.dual.append((ta, ta + length))
            t = ta + r.exponential(4 * FPS)
            while t < ta + length - 4 * FPS:
                self._passing_vehicle(int(t))
                t += r.exponential(7 * FPS)

    def _passing_vehicle(self, t: int) -> None:
        """A vehicle overtaking the ego in the second outgoing lane."""
        r = self.rng
        span = np.arange(t, t + 30 * FPS)
        s = self.s_ego(span) - 12.0 + r.uniform(2.5, 5.0) * (span - t) / FPS
        gap = s - self.s_ego(span)
        keep = np.flatnonzero((gap > -12.0) & (gap < 70.0))
        if len(keep) < 2:
            return
        span, s, gap = span[keep[0]:keep[-1] + 1], s[keep[0]:keep[-1] + 1], gap[keep[0]:keep[-1] + 1]
        flags = np.where((gap > -6.0) & (gap < 8.0), A["Ovtak"], 0)
        self.add(str(r.choice(LEAD_AGENTS, p=LEAD_P)), int(span[0]), int(span[-1]) + 1, s, 3.4, loc=L["OutgoLane"],
                 flags=flags)

    def _pavement_ped(self, s_p: float, side: int) -> None:
        r = self.rng
        d = r.uniform(-5.8, -3.7) if side < 0 else r.uniform(7.2, 9.6)
        t0, t1 = self.frames_near(s_p, behind=6.0, ahead=60.0)
        t1 = min(t1, t0 + 60 * FPS)
        t_ref = int(np.searchsorted(self.s, s_p - 25.0))
        stand = r.random() < 0.3
        speed = 0.0 if stand else r.uniform(0.9, 1.7) * r.choice([-1.0, 1.0])
        push = not stand and r.random() < 0.06
        for k in range(1 + int(r.random() < 0.3) * int(r.integers(1, 3))):
            s = s_p + k * r.uniform(0.5, 1.2) + speed * (np.arange(t0, t1) - t_ref) / FPS
            self.add("Ped", t0, t1, s, d + k * r.uniform(-0.7, 0.7), flags=A["PushObj"] if push and k == 0 else 0)

    def _cyclist_ahead(self, t_spawn: int) -> None:
        """A cyclist in the cycle lane ahead, passed by the ego; some swerve round a parked car."""
        r = self.rng
        t = np.arange(t_spawn, t_spawn + 40 * FPS)
        s = self.s_ego(t_spawn) + r.uniform(40.0, 55.0) + r.uniform(3.5, 5.5) * (t - t_spawn) / FPS
        gap = s - self.s_ego(t)
        keep = np.flatnonzero((gap > -6.0) & (gap < 70.0))
        if len(keep) < 2:
            return
        t, s = t[keep[0]:keep[-1] + 1], s[keep[0]:keep[-1] + 1]
        d = np.full(len(t), -2.5)
        flags = np.zeros(len(t), np.int64)
        if r.random() < 0.25:
            k0 = int(r.integers(0, max(1, len(t) // 2)))
            k1 = min(len(t), k0 + 2 * FPS)
            bump = np.sin(np.linspace(0, np.pi, k1 - k0))
            d[k0:k1] += bump
            flags[k0:k1] = np.where(np.gradient(bump) > 0, A["MovRht"], A["MovLft"])
        self.add("Cyc", int(t[0]), int(t[-1]) + 1, s, d, flags=flags)

    def _vehicle_ahead(self, t: int) -> None:
        """A vehicle in the ego lane ahead, faster than the ego, pulling away."""
        r = self.rng
        if self.reserved[t:t + 30 * FPS].any() or self.v[t] < 3.0:
            return
        span = np.arange(t, t + 40 * FPS)
        s = self.s_ego(t) + r.uniform(12.0, 28.0) + r.uniform(1.15, 1.5) * (self.s_ego(span) - self.s_ego(t))
        last = int(np.searchsorted(s - self.s_ego(span), 75.0))
        self.add(str(r.choice(LEAD_AGENTS, p=LEAD_P)), t, t + last, s[:last], r.uniform(-0.3, 0.3))

    def _decoys(self) -> None:
        """Scenes that look like a cue but are not followed by the ego action (ambiguity)."""
        r = self.rng
        cruise = np.flatnonzero(self.cruise & (self.v > 4.0))
        if not len(cruise):
            return
        n_decoys = min(1 + r.poisson(len(cruise) / (DECOY_EVERY_S * FPS)), len(cruise))
        for k, t in enumerate(np.sort(r.choice(cruise, size=n_decoys, replace=False))):
            kind = "green" if k == 0 else str(r.choice(DECOY_KINDS, p=DECOY_P))  # every video has lit junctions
            s_at = self.s[t] + r.uniform(35.0, 55.0)
            t0, t1 = self.frames_near(s_at, behind=8.0, ahead=65.0)
            if kind == "green":
                self.junctions.append((s_at - 3.0, s_at + 14.0))
                t_near = int(np.searchsorted(self.s, s_at - r.uniform(25.0, 45.0)))
                red_first = r.random() < 0.5  # red on the approach, green before the ego must stop
                phase = self.phases(t - int(r.uniform(4, 15) * FPS), t_near) if red_first else self.phases(self.n,
                                                                                                          self.n)
                self._lights(s_at, phase, other=k == 0 or r.random() < 0.6)
                self._cross_traffic(s_at, t - 6 * FPS, t_near - 2 * FPS, every_s=5.0)
                self._corner_people(s_at, int(np.searchsorted(self.s, s_at)), None)
            elif kind == "waiting":  # pedestrians waiting to cross who let the ego pass
                for _ in range(r.integers(1, 4)):
                    left = r.random() < 0.5
                    self.add("Ped", t0, t1, s_at + r.uniform(-1, 1), -3.6 if left else 7.1, wait=True,
                             loc=L["xing"] if r.random() < 0.5 else (L["LftPav"] if left else L["RhtPav"]))
            elif kind == "hazard":  # a hazard-lit vehicle that does not block the ego lane
                agent = str(r.choice(["Car", "MedVeh", "LarVeh"], p=[0.6, 0.3, 0.1]))
                self.add(agent, t0, t1, s_at, -2.7, flags=A["HazLit"],
                         loc=L["parking"] if r.random() < 0.4 else L["OutgoCycLane"])
            elif kind == "busstop":
                self.add("Bus", t0, t1, s_at, -2.6, loc=L["BusStop"], flags=A["IncatRht"] if r.random() < 0.3 else 0)
                for _ in range(r.integers(1, 5)):
                    self.add("Ped", t0, t1, s_at + r.uniform(-6, 6), r.uniform(-5.2, -3.9), loc=L["BusStop"])
            elif kind == "braking" and not self.reserved[t:t + 14 * FPS].any():  # brakes, then drives on
                k = np.arange(14 * FPS)
                slow = np.clip((k - 3 * FPS) / (2 * FPS), 0, 1) * np.clip((9 * FPS - k) / (2 * FPS), 0, 1)
                gap = 22.0 - 10.0 * slow + 0.02 * np.maximum(0, k - 9 * FPS) ** 1.5
                self.add(str(r.choice(LEAD_AGENTS, p=LEAD_P)), t, t + len(k), self.s_ego(t + k) + gap, 0.0)
                self.reserved[t:t + len(k)] = True
            elif kind == "reverse":  # a car reversing into a parking space
                k = np.arange(t1 - t0) / FPS
                back = np.clip(k - 1.0, 0, 4.0) * 0.8
                self.add("Car", t0, t1, s_at - back, -2.4 - 0.2 * back, loc=L["parking"],
                         flags=np.where((k > 1.0) & (k < 5.0), A["Rev"], 0))
            elif kind == "buslane":
                span = np.arange(t, t + 25 * FPS)
                s = self.s_ego(t) + 30.0 + 1.1 * (self.s_ego(span) - self.s_ego(t))
                self.add("Bus", t, t + len(span), s, -2.9, loc=L["OutgoBusLane"])
