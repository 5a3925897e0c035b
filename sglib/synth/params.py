"""Constants of the mini-ROAD world: frame rate, ego actions, bodies, timings and traffic mixes."""

from __future__ import annotations

FPS = 12
STOP, MOV, TURRHT, TURLFT, MOVRHT, MOVLFT, OVTAK = range(7)

#: Body (width, length, height) in metres.
BODY = {
    "Ped": (0.6, 0.5, 1.75),
    "Car": (1.8, 4.4, 1.5),
    "Cyc": (0.6, 1.8, 1.75),
    "Mobike": (0.8, 2.1, 1.5),
    "MedVeh": (2.0, 5.6, 2.5),
    "LarVeh": (2.5, 10.0, 3.6),
    "Bus": (2.55, 11.0, 3.2),
    "EmVeh": (2.0, 5.6, 2.6),
    "TL": (0.55, 0.3, 1.1),
    "OthTL": (0.55, 0.3, 1.1),
}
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

#: Difficulty levels (``synth_level``; docs/mini_road.md, "Difficulty"). Level 0 is the world
#: above, untouched; every addition of a higher level draws from its own random streams
#: (:mod:`sglib.synth.difficulty`), so level 0 consumes no extra draw.
LEVELS = 3
HIDDEN_CUES = (0.0, 0.25, 0.5)  # share of causal tracks left unannotated (never boxed)
DECOY_RATE = (1.0, 1.5, 2.0)  # decoy rate multiplier (extra decoys: rate x (multiplier - 1))
REACTION_JITTER_S = (0.0, 1.0, 2.0)  # each episode's cue moved earlier by U(0, x) s: a longer, wider reaction delay
BOUNDARY_JITTER = ((0.0, 0), (3.0, 8), (6.0, 16))  # extra annotator shift of ego-label boundaries: (sd, max) frames
