"""What mini-ROAD's camera sees of a simulated video: boxes, true depth and labels per agent.

A level pinhole camera (focal length :data:`FOCAL` px, horizon at row :data:`CY`, height
:data:`CAM_H` m) rides on the ego. An agent at camera depth ``z`` and lateral ``x`` projects
to a box whose bottom edge is its ground contact (farther = smaller and higher in the image).
Its relative inverse depth (RID) is ``(1 / z) / max inverse depth of the frame``; the frame
maximum is the ground at the image's bottom row (:data:`Z_BOTTOM` m ahead) unless an agent
is closer. So RID = Z_BOTTOM / z: the paper's proximity thresholds 0.15 / 0.30 fall at about
14 m and 7 m.

Labels follow ROAD's vocabulary from the agent's motion relative to the ego's heading
(MovAway, MovTow, Stop or Wait2X, XingFmLft/XingFmRht/Xing/Mov sideways, TurLft/TurRht,
Brake) plus the bits the scenario set (lights' colours, HazLit, indicators, PushObj, ...);
locations come from the lane band the agent stands in (VehLane becomes OutgoLane while the
ego is in the other lane, road bands inside a junction become Jun) unless the scenario set
them (xing, BusStop, parking, Pav, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .synth_vocab import ACTION_BIT as A
from .synth_vocab import LOC_BIT as L
from .synth_world import BODY, FPS, World

WIDTH, HEIGHT = 320, 240
FOCAL = 200.0  # px: a 77 degree horizontal field of view
CX, CY = WIDTH / 2.0, 0.42 * HEIGHT
CAM_H = 1.5
#: Inverse depth of the ground at the centre of the image's bottom row, 1/m.
GROUND_MAX_INVD = (HEIGHT - 0.5 - CY) / (FOCAL * CAM_H)
Z_BOTTOM = 1.0 / GROUND_MAX_INVD

RANGE = {"Ped": 45.0, "Cyc": 50.0, "TL": 45.0, "OthTL": 40.0}  # farthest annotated distance, m
VEHICLE_RANGE = 60.0
VEHICLES = ("Car", "Mobike", "MedVeh", "LarVeh", "Bus", "EmVeh", "Cyc")
LANE_EDGES = np.array([-7.0, -3.25, -1.75, 1.75, 5.25, 6.75, 10.5])
_BAND_BITS = np.array([L[n] for n in ("LftPav", "OutgoCycLane", "VehLane", "IncomLane", "IncomCycLane", "RhtPav")],
                      np.int64)
MOVING = 0.35  # m/s
BRAKING = -1.2  # m/s^2
TURNING = 0.15  # rad/s
MIN_INSIDE = 0.35  # share of a box inside the image for it to be annotated


@dataclass
class Observation:
    """One row per annotated (visible) agent box of a video, sorted by frame then track."""

    track: np.ndarray  # int64 index into World.tracks
    frame: np.ndarray  # int64, 0-based
    box: np.ndarray  # float64 (M, 4) pixels x1, y1, x2, y2, clipped to the image
    z: np.ndarray  # float64 camera depth of the agent's near face, m
    actions: np.ndarray  # int64 bits over all_action_labels
    locs: np.ndarray  # int64 bits over all_loc_labels
    rid: np.ndarray  # float64 true relative inverse depth (the value painted in the box)


def _per_track(values, lengths: np.ndarray, dtype) -> np.ndarray:
    return np.concatenate([np.broadcast_to(np.asarray(v, dtype), (n,)) for v, n in zip(values, lengths)])


def _rate(x: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Per-second rate of change of ``x`` within each track (central differences, one-sided at ends)."""
    out = np.gradient(x) * FPS
    out[starts] = (x[starts + 1] - x[starts]) * FPS
    out[ends - 1] = (x[ends - 1] - x[ends - 2]) * FPS
    return out


def observe(world: World) -> Observation:
    """Project every track, keep what the camera annotates and derive its labels."""
    tracks = world.tracks
    lengths = np.array([len(t.s) for t in tracks])
    ends = np.cumsum(lengths)
    starts = ends - lengths
    tid = np.repeat(np.arange(len(tracks)), lengths)
    frame = np.concatenate([np.arange(t.t0, t.t1) for t in tracks])
    s, d = np.concatenate([t.s for t in tracks]), np.concatenate([t.d for t in tracks])
    s0 = np.repeat([t.s0 for t in tracks], lengths)
    frozen = ~np.isnan(s0)
    s_ref = np.where(frozen, s0, s)
    along = np.where(frozen, s - s_ref, 0.0)
    px, pz, ph = world.at(s_ref)
    x = px + along * np.sin(ph) + d * np.cos(ph)
    zw = pz + along * np.cos(ph) - d * np.sin(ph)

    vx, vz = _rate(x, starts, ends), _rate(zw, starts, ends)
    speed = np.hypot(vx, vz)
    accel = _rate(speed, starts, ends)
    ax, az = _rate(vx, starts, ends), _rate(vz, starts, ends)
    yaw = np.where(speed > MOVING, (vz * ax - vx * az) / np.maximum(speed, 1e-6) ** 2, 0.0)
    moving = speed > MOVING
    heading = np.where(moving, np.arctan2(vx, vz), ph + np.repeat([t.heading for t in tracks], lengths))

    cam = world.cam_psi[frame]
    sin_c, cos_c = np.sin(cam), np.cos(cam)
    rx, rz = x - world.ego_xz[frame, 0], zw - world.ego_xz[frame, 1]
    zc = rx * sin_c + rz * cos_c
    xc = rx * cos_c - rz * sin_c
    rel = heading - cam
    body = np.array([BODY[t.agent] for t in tracks])[tid]
    w_vis = body[:, 0] * np.abs(np.cos(rel)) + body[:, 1] * np.abs(np.sin(rel))
    d_vis = body[:, 1] * np.abs(np.cos(rel)) + body[:, 0] * np.abs(np.sin(rel))
    zn = zc - d_vis / 2
    elev = np.repeat([t.elev for t in tracks], lengths)
    safe = np.maximum(zn, 1e-3)
    raw = np.stack([CX + FOCAL * (xc - w_vis / 2) / safe, CY + FOCAL * (CAM_H - elev - body[:, 2]) / safe,
                    CX + FOCAL * (xc + w_vis / 2) / safe, CY + FOCAL * (CAM_H - elev) / safe], axis=1)
    box = np.clip(raw, 0, [WIDTH, HEIGHT, WIDTH, HEIGHT])
    bw, bh = box[:, 2] - box[:, 0], box[:, 3] - box[:, 1]
    inside = bw * bh / np.maximum((raw[:, 2] - raw[:, 0]) * (raw[:, 3] - raw[:, 1]), 1e-9)
    reach = np.array([RANGE.get(t.agent, VEHICLE_RANGE) for t in tracks])[tid]
    keep = (zn > 1.0) & (zc < reach) & (inside >= MIN_INSIDE) & (bw >= 2.0) & (bh >= 4.0)

    actions = _actions(tracks, lengths, tid, moving, accel, yaw, vx, vz, sin_c, cos_c, speed)
    locs = _locations(world, tracks, lengths, d, s_ref, frame)
    order = np.flatnonzero(keep)
    order = order[np.lexsort((tid[order], frame[order]))]
    invd = 1.0 / zn[order]
    frame_max = np.full(world.n, GROUND_MAX_INVD)
    np.maximum.at(frame_max, frame[order], invd)
    return Observation(track=tid[order], frame=frame[order], box=box[order], z=zn[order], actions=actions[order],
                       locs=locs[order], rid=invd / frame_max[frame[order]])


def _actions(tracks, lengths, tid, moving, accel, yaw, vx, vz, sin_c, cos_c, speed) -> np.ndarray:
    """Action bits: the scenario's flags plus ROAD motion labels relative to the ego's heading."""
    flags = _per_track([t.flags for t in tracks], lengths, np.int64)
    wait = _per_track([t.wait for t in tracks], lengths, bool)
    motion = np.repeat([t.motion for t in tracks], lengths)
    vehicle = np.repeat([t.agent in VEHICLES for t in tracks], lengths)
    cross = np.repeat([t.cross for t in tracks], lengths)
    unit = np.maximum(speed, 1e-6)
    ahead = (vx * sin_c + vz * cos_c) / unit  # cosine between the agent's motion and the ego's heading
    rightward = (vx * cos_c - vz * sin_c) > 0
    turning = vehicle & moving & (np.abs(yaw) > TURNING)
    lengthwise = np.abs(ahead) >= 0.5
    xing_fm = np.where(rightward, A["XingFmLft"], A["XingFmRht"])
    sideways = np.where(vehicle | (cross == "XingFm"), xing_fm, np.where(cross == "Xing", A["Xing"], A["Mov"]))
    go = np.where(turning, np.where(yaw > 0, A["TurRht"], A["TurLft"]),
                  np.where((cross == "Xing") & ~vehicle, A["Xing"],
                           np.where(lengthwise, np.where(ahead > 0, A["MovAway"], A["MovTow"]), sideways)))
    go = np.where((flags & A["Rev"]) > 0, 0, go)
    derived = np.where(moving, go, np.where(wait, A["Wait2X"], A["Stop"]))
    derived |= np.where(vehicle & moving & (accel < BRAKING), A["Brake"], 0)
    return flags | np.where(motion, derived, 0)


def _locations(world: World, tracks, lengths, d, s_ref, frame) -> np.ndarray:
    """Location bits: the scenario's, else the lane band (VehLane/OutgoLane by the ego's lane; Jun in junctions)."""
    given = [t.loc is not None for t in tracks]
    fixed = _per_track([t.loc if t.loc is not None else 0 for t in tracks], lengths, np.int64)
    band = np.clip(np.searchsorted(LANE_EDGES, d) - 1, 0, len(_BAND_BITS) - 1)
    loc = _BAND_BITS[band]
    loc = np.where((loc == L["VehLane"]) & (world.ego_lane[frame] == 1), L["OutgoLane"], loc)
    on_road = (band >= 1) & (band <= 4)
    in_junction = np.zeros(len(d), bool)
    for lo, hi in world.junctions:
        in_junction |= (s_ref > lo) & (s_ref < hi)
    loc = np.where(on_road & in_junction, L["Jun"], loc)
    lights = np.repeat([not t.motion for t in tracks], lengths)
    return np.where(np.repeat(given, lengths), fixed, np.where(lights, 0, loc))
