"""Decoys: scenes during cruising that look like a cue but are not followed by the ego action.

Mixed into :class:`sglib.synth.world.World`.
"""

from __future__ import annotations

import numpy as np

from sglib.synth.params import DECOY_EVERY_S, DECOY_KINDS, DECOY_P, FPS, LEAD_AGENTS, LEAD_P
from sglib.synth.vocab import ACTION_BIT as A
from sglib.synth.vocab import LOC_BIT as L


class Decoys:
    """Green junctions, waiting pedestrians, hazard-lit or bus-stop vehicles, a lead braking and going on, ..."""

    def _decoys(self) -> None:
        """Scenes that look like a cue but are not followed by the ego action (ambiguity)."""
        r = self.rng
        cruise = np.flatnonzero(self.cruise & (self.v > 4.0))
        if not len(cruise):
            return
        n_decoys = min(1 + r.poisson(len(cruise) / (DECOY_EVERY_S * FPS)), len(cruise))
        for k, t in enumerate(np.sort(r.choice(cruise, size=n_decoys, replace=False))):
            self._decoy_scene(k, int(t))

    def _extra_decoys(self, rate: float, rng: np.random.Generator) -> None:
        """More decoys (difficulty levels): ``rate`` times the base rate, drawn from ``rng`` only."""
        own, self.rng = self.rng, rng
        try:
            cruise = np.flatnonzero(self.cruise & (self.v > 4.0))
            if not len(cruise) or rate <= 0:
                return
            n_extra = min(rng.poisson(rate * len(cruise) / (DECOY_EVERY_S * FPS)), len(cruise))
            for t in np.sort(rng.choice(cruise, size=n_extra, replace=False)):
                self._decoy_scene(1, int(t))
        finally:
            self.rng = own

    def _decoy_scene(self, k: int, t: int) -> None:
        """One decoy scene at frame ``t``; the first (``k`` 0) of a video is a lit green junction."""
        r = self.rng
        kind = "green" if k == 0 else str(r.choice(DECOY_KINDS, p=DECOY_P))  # every video has lit junctions
        s_at = self.s[t] + r.uniform(35.0, 55.0)
        t0, t1 = self.frames_near(s_at, behind=8.0, ahead=65.0)
        if kind == "green":
            self.junctions.append((s_at - 3.0, s_at + 14.0))
            t_near = int(np.searchsorted(self.s, s_at - r.uniform(25.0, 45.0)))
            red_first = r.random() < 0.5  # red on the approach, green before the ego must stop
            phase = self.phases(t - int(r.uniform(4, 15) * FPS), t_near) if red_first else self.phases(self.n, self.n)
            self._lights(s_at, phase, other=k == 0 or r.random() < 0.6)
            self._cross_traffic(s_at, t - 6 * FPS, t_near - 2 * FPS, every_s=5.0)
            self._corner_people(s_at, int(np.searchsorted(self.s, s_at)), None)
        elif kind == "waiting":  # pedestrians waiting to cross who let the ego pass
            for _ in range(r.integers(1, 4)):
                left = r.random() < 0.5
                self.add(
                    "Ped",
                    t0,
                    t1,
                    s_at + r.uniform(-1, 1),
                    -3.6 if left else 7.1,
                    wait=True,
                    loc=L["xing"] if r.random() < 0.5 else (L["LftPav"] if left else L["RhtPav"]),
                )
        elif kind == "hazard":  # a hazard-lit vehicle that does not block the ego lane
            agent = str(r.choice(["Car", "MedVeh", "LarVeh"], p=[0.6, 0.3, 0.1]))
            self.add(
                agent,
                t0,
                t1,
                s_at,
                -2.7,
                flags=A["HazLit"],
                loc=L["parking"] if r.random() < 0.4 else L["OutgoCycLane"],
            )
        elif kind == "busstop":
            self.add("Bus", t0, t1, s_at, -2.6, loc=L["BusStop"], flags=A["IncatRht"] if r.random() < 0.3 else 0)
            for _ in range(r.integers(1, 5)):
                self.add("Ped", t0, t1, s_at + r.uniform(-6, 6), r.uniform(-5.2, -3.9), loc=L["BusStop"])
        elif kind == "braking" and not self.reserved[t : t + 14 * FPS].any():  # brakes, then drives on
            k = np.arange(14 * FPS)
            slow = np.clip((k - 3 * FPS) / (2 * FPS), 0, 1) * np.clip((9 * FPS - k) / (2 * FPS), 0, 1)
            gap = 22.0 - 10.0 * slow + 0.02 * np.maximum(0, k - 9 * FPS) ** 1.5
            self.add(str(r.choice(LEAD_AGENTS, p=LEAD_P)), t, t + len(k), self.s_ego(t + k) + gap, 0.0)
            self.reserved[t : t + len(k)] = True
        elif kind == "reverse":  # a car reversing into a parking space
            k = np.arange(t1 - t0) / FPS
            back = np.clip(k - 1.0, 0, 4.0) * 0.8
            self.add(
                "Car",
                t0,
                t1,
                s_at - back,
                -2.4 - 0.2 * back,
                loc=L["parking"],
                flags=np.where((k > 1.0) & (k < 5.0), A["Rev"], 0),
            )
        elif kind == "buslane":
            span = np.arange(t, t + 25 * FPS)
            s = self.s_ego(t) + 30.0 + 1.1 * (self.s_ego(span) - self.s_ego(t))
            self.add("Bus", t, t + len(span), s, -2.9, loc=L["OutgoBusLane"])
