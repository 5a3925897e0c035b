"""Lateral manoeuvres: going round a stopped vehicle (MovRht/MovLft) and overtaking a slow one.

Mixed into :class:`sglib.synth.world.World`.
"""

from __future__ import annotations

import numpy as np

from sglib.synth.params import A_ACC, A_DEC, BYPASS_HOLD_M, BYPASS_PRE, FPS, MOVLFT, MOVRHT, OVERTAKE_PRE, OVTAK
from sglib.synth.vocab import ACTION_BIT as A
from sglib.synth.vocab import LOC_BIT as L


def smoothstep(n: int) -> np.ndarray:
    x = (np.arange(n) + 0.5) / max(n, 1)
    return x * x * (3 - 2 * x)


class Manoeuvres:
    """The ``bypass`` and ``overtake`` episodes and the vehicle each goes round."""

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
        self.cap[t_m1 - 12 : end] = np.minimum(self.cap[t_m1 - 12 : end], v_b)
        self._ramp(end, v_b, A_ACC[0], after=True)
        first = e["first"]
        off = 2.9 if first == "R" else -1.9
        self.lat[t_m1 : t_m1 + n1] = off * smoothstep(n1)
        self.lat[t_m1 + n1 : t_m2] = off
        self.lat[t_m2:end] = off * (1 - smoothstep(n2))
        self.label[t_m1 : t_m1 + n1] = MOVRHT if first == "R" else MOVLFT
        self.label[t_m2:end] = MOVLFT if first == "R" else MOVRHT
        self.placements.append(lambda: self._place_obstacle(first, t_m1 + n1 + hold // 2, t_m1, end))

    def _ep_overtake(self, t0: int, e: dict) -> None:
        """Overtaking a slow vehicle through the incoming lane, after closing in on it."""
        n = e["len"]
        t_o0 = t0 + OVERTAKE_PRE + int(self.rng.integers(0, 48))
        t_o1 = t_o0 + n
        ramp = int(0.35 * n)
        self.lat[t_o0 : t_o0 + ramp] = 3.3 * smoothstep(ramp)
        self.lat[t_o0 + ramp : t_o1 - ramp] = 3.3
        self.lat[t_o1 - ramp : t_o1] = 3.3 * (1 - smoothstep(ramp))
        self.label[t_o0:t_o1] = OVTAK
        self.placements.append(lambda: self._place_slow_vehicle(t_o0, t_o1))

    def _place_obstacle(self, first: str, t_pass: int, t_m1: int, end: int) -> None:
        """What the ego goes round: a hazard-lit vehicle or a bus at the kerb, or a car waiting to turn right.

        The vehicle (not the people at the bus stop) causes the moves over [t_m1, end).
        """
        r = self.rng
        n0 = len(self.tracks)
        s_obs = self.s[t_pass]
        t0, t1 = self.frames_near(s_obs, behind=8.0, ahead=70.0)
        self.reserved[t0:t1] = True
        if first == "L":
            self.add(
                str(r.choice(["Car", "MedVeh", "Bus"], p=[0.7, 0.2, 0.1])), t0, t1, s_obs, 0.9, flags=A["IncatRht"]
            )
            self.cue(t_m1, end, self.since(n0))
            return
        agent = str(r.choice(["Car", "MedVeh", "LarVeh", "Bus"], p=[0.5, 0.25, 0.1, 0.15]))
        if agent == "Bus":
            self.add("Bus", t0, t1, s_obs, -1.4, loc=L["BusStop"])
            self.cue(t_m1, end, self.since(n0))
            for _ in range(r.integers(2, 6)):
                self.add("Ped", t0, t1, s_obs + r.uniform(-5, 5), r.uniform(-5.0, -3.8), loc=L["BusStop"])
            return
        loc = int(r.choice([L["parking"], L["OutgoCycLane"], L["OutgoLane"]], p=[0.3, 0.35, 0.35]))
        self.add(agent, t0, t1, s_obs, -1.3, flags=A["HazLit"], loc=loc)
        self.cue(t_m1, end, self.since(n0))

    def _place_slow_vehicle(self, t_o0: int, t_o1: int) -> None:
        """A slow vehicle ahead in the ego lane that the ego closes in on, then overtakes."""
        r = self.rng
        n0 = len(self.tracks)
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
            t, s = t[keep[0] : keep[-1] + 1], s[keep[0] : keep[-1] + 1]
            self.add(agent, int(t[0]), int(t[-1]) + 1, s, -0.9 if agent in ("Cyc", "Mobike") else 0.0)
            self.reserved[max(0, t[0]) : t_o1] = True
        self.cue(t_o0, t_o1, self.since(n0))
