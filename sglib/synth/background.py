"""Background traffic on every stretch: pavement pedestrians, oncoming and passing vehicles, cyclists.

Mixed into :class:`sglib.synth.world.World`; placed after the episodes' agents, then the decoys.
"""

from __future__ import annotations

import numpy as np

from sglib.synth.params import (
    AHEAD_EVERY_S,
    CYCLIST_EVERY_S,
    DUAL_P,
    FPS,
    LEAD_AGENTS,
    LEAD_P,
    ONCOMING_AGENTS,
    ONCOMING_EVERY_S,
    ONCOMING_P,
    ONCOMING_SPEED,
    PED_DENSITY,
)
from sglib.synth.vocab import ACTION_BIT as A
from sglib.synth.vocab import LOC_BIT as L


class BackgroundTraffic:
    """Agents that cause nothing: they fill the scene around and between the episodes."""

    def _background(self) -> None:
        r = self.rng
        span = np.arange(-30.0, self.s[-1] + 80.0, 1.0)
        busy = 1 + 0.6 * sum(
            np.sin(2 * np.pi * span / p + ph) for p, ph in zip(r.uniform(150, 600, 2), r.uniform(0, 6.3, 2))
        )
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
        n0 = len(self.tracks)
        self._decoys()
        if self.extra_decoys:  # difficulty levels: (rate, own random stream)
            self._extra_decoys(*self.extra_decoys)
        if self.record:
            self.decoy_tracks = self.since(n0)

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
        span, s, gap = span[keep[0] : keep[-1] + 1], s[keep[0] : keep[-1] + 1], gap[keep[0] : keep[-1] + 1]
        flags = np.where((gap > -6.0) & (gap < 8.0), A["Ovtak"], 0)
        self.add(
            str(r.choice(LEAD_AGENTS, p=LEAD_P)),
            int(span[0]),
            int(span[-1]) + 1,
            s,
            3.4,
            loc=L["OutgoLane"],
            flags=flags,
        )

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
        t, s = t[keep[0] : keep[-1] + 1], s[keep[0] : keep[-1] + 1]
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
        if self.reserved[t : t + 30 * FPS].any() or self.v[t] < 3.0:
            return
        span = np.arange(t, t + 40 * FPS)
        s = self.s_ego(t) + r.uniform(12.0, 28.0) + r.uniform(1.15, 1.5) * (self.s_ego(span) - self.s_ego(t))
        last = int(np.searchsorted(s - self.s_ego(span), 75.0))
        self.add(str(r.choice(LEAD_AGENTS, p=LEAD_P)), t, t + last, s[:last], r.uniform(-0.3, 0.3))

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
