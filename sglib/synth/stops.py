"""Stop episodes away from junctions: in a queue behind a lead, at a zebra, or for nothing visible.

Mixed into :class:`sglib.synth.world.World`; the lead vehicle and crossing pedestrians also
serve junctions.
"""

from __future__ import annotations

import numpy as np

from sglib.synth.params import BODY, CREEP_MAX, FPS, LEAD_AGENTS, LEAD_P, MOV, PRE
from sglib.synth.vocab import ACTION_BIT as A
from sglib.synth.vocab import LOC_BIT as L


class StopEpisodes:
    """The ``lead``, ``ped`` and ``none`` episodes and the agents that cause them."""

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
            self.cap[tc : tc + creep] = np.minimum(np.minimum(k + 1, creep - k) / FPS, 1.8)
            self.label[tc : tc + creep] = MOV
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
        self.cue(t_s, t_s + e["stop"], [])  # nothing causes it

    def _place_lead_stop(self, t0: int, t_go: int) -> None:
        """The lead vehicle the ego queues behind (the cause)."""
        n0 = len(self.tracks)
        agent, gap = self._lead_gap(str(self.rng.choice(LEAD_AGENTS, p=LEAD_P)))
        self._lead(t0, t_go, agent, gap, int(self.rng.integers(12, 36)))
        self.cue(t0, t_go, self.since(n0))

    def _place_crossing(self, t_s: int, t_go: int, a_dec: float) -> None:
        """Pedestrians crossing a zebra in front of the ego; the first makes it brake, the last lets it go."""
        r = self.rng
        n0 = len(self.tracks)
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
        self.cue(t_s, t_go, self.since(n0))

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
        self.add(
            "Ped",
            t0,
            t0 + len(tt),
            s_x + r.uniform(-0.6, 0.6) + walk_off,
            d,
            loc=loc,
            wait=tt < 0,
            cross="XingFm",
            flags=A["PushObj"] if r.random() < 0.08 else 0,
        )

    def _lead(self, t_in: int, t_out: int, agent: str, gap: float, delta: int, flags=None) -> None:
        """A vehicle ahead in the ego lane repeating the ego's motion ``delta`` frames earlier.

        Before ``t_in`` it is farther ahead (the ego closes in); after ``t_out`` it pulls
        away. ``flags``: action bits per video frame, or None.
        """
        r = self.rng
        t = np.arange(t_in - int(r.uniform(6, 14) * FPS), t_out + int(r.uniform(10, 16) * FPS))
        s = (
            self.s_ego(t + delta)
            + gap
            + 0.5 * np.maximum(0.0, self.s_ego(t_in) - self.s_ego(t))
            + 0.6 * np.maximum(0.0, self.s_ego(t) - self.s_ego(t_out))
        )
        bits = 0 if flags is None else flags[np.clip(t, 0, self.n - 1)]
        self.add(agent, int(t[0]), int(t[-1]) + 1, s, 0.0, flags=bits)
        self.reserved[max(0, t[0]) : max(0, t[-1])] = True

    def _lead_gap(self, agent: str) -> tuple[str, float]:
        return agent, BODY[agent][1] / 2 + 2.2 + self.rng.uniform(1.0, 3.0)
