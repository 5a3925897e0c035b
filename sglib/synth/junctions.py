"""Junction episodes: a stop at a red light or to give way, a turn, or both; lights and cross traffic.

Mixed into :class:`sglib.synth.world.World`; the lights, cross traffic and corner people also
make the decoys' green junctions.
"""

from __future__ import annotations

import numpy as np

from sglib.synth.params import (
    A_ACC,
    A_DEC,
    CROSS_AGENTS,
    CROSS_P,
    FPS,
    GREEN,
    LEAD_AGENTS,
    LEAD_P,
    PRE,
    RED,
    TURLFT,
    TURRHT,
)
from sglib.synth.vocab import ACTION_BIT as A
from sglib.synth.vocab import LOC_BIT as L


class JunctionEpisodes:
    """The ``junction`` episode and the junction scene: lights, cross traffic, corner people, leads."""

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

    def _place_junction(self, e: dict, t_s, t_go, t_a0: int, t_a1, a_dec: float) -> None:
        """Lights (red before a light stop, else sometimes green), cross traffic, leads and people.

        Causes: of a stop, the ego's lights (at a light) or the traffic it gives way to, and the
        lead vehicle; of a turn, every agent of the junction.
        """
        r = self.rng
        cause, turn = e.get("cause"), e.get("turn")
        first = len(self.tracks)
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
        stop_causes = [i for i in self.since(first) if self.tracks[i].agent == "TL"]  # the ego's lights
        n0 = len(self.tracks)
        if t_s is not None and cause in ("light", "yield"):
            self._cross_traffic(s_line, t_s, t_go - 2 * FPS, every_s=4.0 if cause == "light" else 3.0)
            if turn == "R" and cause == "yield":
                self._oncoming_stream(s_line, t_s, t_go - FPS)
            if cause == "yield":
                stop_causes = self.since(n0)
        else:
            self._cross_traffic(s_line, t_arrive - 14 * FPS, t_arrive - 3 * FPS, every_s=6.0)
        if t_s is not None and cause == "light" and r.random() < 0.5:  # people cross on the red
            t = t_s + int(r.uniform(1, 6) * FPS)
            while t < t_go - 10 * FPS:
                self._crossing_ped(s_line + 0.5, t, r.random() < 0.5, r.uniform(1.0, 1.6), r.uniform(0.5, 4.0))
                t += int(r.uniform(2, 12) * FPS)
        n0 = len(self.tracks)
        if t_s is not None and cause == "light" and r.random() < 0.5:
            self._lead_at(t_s, t_go, turn, t_a0, t_a1)
        elif turn and r.random() < 0.4:
            self._lead_at(None, None, turn, t_a0, t_a1)
        stop_causes += self.since(n0)
        if turn and r.random() < 0.6:  # a car waiting in the side road the ego turns into, clear of its path
            d, s = (-9.0, s_line + 3.5) if turn == "L" else (11.0, s_line + 2.0)
            t0, t1 = self.frames_near(s, behind=-3.0, ahead=50.0)
            self.add(str(r.choice(["Car", "Car", "MedVeh"])), t0, t1, s, d, s0=s_line, loc=L["Jun"], heading=np.pi / 2)
        self._corner_people(s_line, t_arrive, turn)
        if t_s is not None:
            self.cue(t_s, t_go, stop_causes)
        if turn:
            self.cue(t_a0, t_a1, self.since(first), not_before=0 if t_go is None else t_go)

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
            self.add(
                "OthTL",
                t0,
                t1,
                s_line + 5.0,
                d,
                s0=s_line,
                flags=bits[cross_phase[t0:t1]],
                motion=False,
                elev=2.3,
                heading=np.pi / 2,
            )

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
                self.add(
                    "Ped",
                    t0,
                    t1,
                    along,
                    kerb + side * 1.5,
                    s0=s_line,
                    loc=L["xing"] | L["Jun"],
                    cross="Xing",
                    heading=np.pi / 2,
                )
            else:
                walk = r.uniform(0.8, 1.5) * r.choice([-1.0, 0.0, 1.0])
                self.add(
                    "Ped",
                    t0,
                    t1,
                    s,
                    kerb + side * (2.5 + np.clip(walk * k, -2.0, 12.0)),
                    s0=s_line,
                    loc=L["Pav"],
                    heading=np.pi / 2,
                )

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
            flags[on : max(on, t_a1 - delta)] = A["IncatLft"] if turn == "L" else A["IncatRht"]
        self._lead(t_in, t_out, agent, gap, delta, flags)

    def _oncoming_stream(self, s_line: float, t_from: int, t_to: int) -> None:
        """Oncoming vehicles the ego gives way to before turning right (straight through the junction)."""
        r = self.rng
        t = t_from - int(r.uniform(1, 3) * FPS)
        while t < t_to - 2 * FPS:
            self._oncoming(int(t), str(r.choice(["Car", "Car", "MedVeh", "Bus"])), s0=s_line)
            t += int(r.uniform(1.5, 4.5) * FPS)
