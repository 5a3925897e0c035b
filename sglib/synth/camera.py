"""What mini-ROAD's camera sees of a simulated video: boxes, true depth and labels per agent.

A level pinhole camera (focal length :data:`FOCAL` px, horizon at row :data:`CY`, height
:data:`CAM_H` m) rides on the ego. An agent's box is the image of its body, a box standing on
its footprint (cut at the near plane): farther = smaller and higher in the image, its bottom
edge on the ground. Its depth ``z`` is the nearest point of the footprint, and its relative
inverse depth (RID) ``(1 / z) / max inverse depth of the frame``; the frame maximum is the
ground at the image's bottom row, 2.15 m ahead, unless an agent is closer. So RID = 2.15 m / z:
the paper's proximity thresholds 0.15 / 0.30 fall at about 14 m and 7 m.
Agents are annotated within a range per class, when enough of the box is in the image, not
hidden behind nearer agents and not filling the whole image.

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

from sglib.synth.vocab import ACTION_BIT as A
from sglib.synth.vocab import LOC_BIT as L
from sglib.synth.params import BODY, FPS
from sglib.synth.world import World

WIDTH, HEIGHT = 320, 240
FOCAL = 200.0  # px: a 77 degree horizontal field of view
CX, CY = WIDTH / 2.0, 0.42 * HEIGHT
CAM_H = 1.5
#: Inverse depth of the ground at the centre of the image's bottom row (2.15 m ahead), 1/m.
GROUND_MAX_INVD = (HEIGHT - 0.5 - CY) / (FOCAL * CAM_H)

RANGE = {"Ped": 45.0, "Cyc": 50.0, "TL": 45.0, "OthTL": 40.0}  # farthest annotated distance, m
VEHICLE_RANGE = 60.0
VEHICLES = ("Car", "Mobike", "MedVeh", "LarVeh", "Bus", "EmVeh", "Cyc")
LANE_EDGES = np.array([-7.0, -3.25, -1.75, 1.75, 5.25, 6.75, 10.5])
_BAND_BITS = np.array(
    [L[n] for n in ("LftPav", "OutgoCycLane", "VehLane", "IncomLane", "IncomCycLane", "RhtPav")], np.int64
)
MOVING = 0.35  # m/s
BRAKING = -1.2  # m/s^2
TURNING = 0.15  # rad/s
MIN_INSIDE = 0.35  # share of a box inside the image for it to be annotated ...
MIN_CUT_PX = 20.0  # ... or, cut by the image edge, at least this wide and high
NEAR = 1.0  # near plane of the camera, m
MAX_COVERED = 0.6  # boxes hidden more than this by nearer agents are not annotated


@dataclass
class Observation:
    """One row per annotated (visible) agent box of a video, sorted by frame then track."""

    track: np.ndarray  # int64 index into World.tracks
    frame: np.ndarray  # int64, 0-based
    box: np.ndarray  # float64 (M, 4) pixels x1, y1, x2, y2, clipped to the image
    z: np.ndarray  # float64 camera depth of the nearest point of the agent, m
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
    body = np.array([BODY[t.agent] for t in tracks])[tid]
    elev = np.repeat([t.elev for t in tracks], lengths)
    rel = heading - cam
    raw, zn = _footprint_box(xc, zc, rel, body, elev)
    box = np.clip(raw, 0, [WIDTH, HEIGHT, WIDTH, HEIGHT])
    bw, bh = box[:, 2] - box[:, 0], box[:, 3] - box[:, 1]
    inside = bw * bh / np.maximum((raw[:, 2] - raw[:, 0]) * (raw[:, 3] - raw[:, 1]), 1e-9)
    reach = np.array([RANGE.get(t.agent, VEHICLE_RANGE) for t in tracks])[tid]
    seen = (inside >= MIN_INSIDE) | ((bw >= MIN_CUT_PX) & (bh >= MIN_CUT_PX))
    along = np.abs(xc * np.sin(rel) + zc * np.cos(rel))  # the camera in the agent's own frame
    across = np.abs(xc * np.cos(rel) - zc * np.sin(rel))
    clear = (along > body[:, 1] / 2 + 0.3) | (across > body[:, 0] / 2 + 0.3)  # never inside an agent
    keep = np.isfinite(zn) & (zc < reach) & seen & (bw >= 2.0) & (bh >= 4.0) & clear
    keep[keep] = _covered(frame[keep], box[keep], zn[keep]) <= MAX_COVERED
    keep &= ~_fills_view(box)

    actions = _actions(tracks, lengths, tid, moving, accel, yaw, vx, vz, sin_c, cos_c, speed)
    locs = _locations(world, tracks, lengths, d, s_ref, frame)
    order = np.flatnonzero(keep)
    order = order[np.lexsort((tid[order], frame[order]))]
    invd = 1.0 / zn[order]
    frame_max = np.full(world.n, GROUND_MAX_INVD)
    np.maximum.at(frame_max, frame[order], invd)
    return Observation(
        track=tid[order],
        frame=frame[order],
        box=box[order],
        z=zn[order],
        actions=actions[order],
        locs=locs[order],
        rid=invd / frame_max[frame[order]],
    )


def _fills_view(box: np.ndarray) -> np.ndarray:
    """Boxes covering the whole image: a camera that sees one agent's body and nothing else
    has no scene (its depth map would be one value). They are dropped after they hid the
    agents behind them, so the frame keeps the ground only."""
    return (box[:, 0] <= 0) & (box[:, 1] <= 0) & (box[:, 2] >= WIDTH) & (box[:, 3] >= HEIGHT)


def _covered(frame: np.ndarray, box: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Share of each box covered by the boxes of nearer agents in its frame (pairwise sum, at most 1)."""
    order = np.lexsort((z, frame))
    f = frame[order]
    n = np.diff(np.concatenate([np.searchsorted(f, f, side="left")[np.r_[True, f[1:] != f[:-1]]], [len(f)]]))
    first = np.repeat(np.cumsum(n) - n, n * n)
    k = np.repeat(n, n * n)
    flat = np.arange(int((n * n).sum())) - np.repeat(np.cumsum(n * n) - n * n, n * n)
    i, j = first + flat // k, first + flat % k
    near = j < i  # sorted by depth within the frame: j is nearer
    i, j = order[i[near]], order[j[near]]
    w = np.clip(np.minimum(box[i, 2], box[j, 2]) - np.maximum(box[i, 0], box[j, 0]), 0, None)
    h = np.clip(np.minimum(box[i, 3], box[j, 3]) - np.maximum(box[i, 1], box[j, 1]), 0, None)
    area = np.maximum((box[i, 2] - box[i, 0]) * (box[i, 3] - box[i, 1]), 1e-9)
    return np.minimum(np.bincount(i, weights=w * h / area, minlength=len(z)), 1.0)


def _footprint_box(xc, zc, rel, body, elev):
    """Image box of each agent's body (its footprint cut at the near plane) and its nearest depth.

    Rows with nothing in front of the near plane get depth inf.
    """
    hx, hz = np.sin(rel), np.cos(rel)  # the body's heading in camera coordinates
    half_l, half_w = body[:, 1:2] / 2, body[:, 0:1] / 2
    signs_l, signs_w = np.array([1, 1, -1, -1]), np.array([1, -1, -1, 1])
    cx = xc[:, None] + signs_l * half_l * hx[:, None] + signs_w * half_w * hz[:, None]
    cz = zc[:, None] + signs_l * half_l * hz[:, None] - signs_w * half_w * hx[:, None]
    nx, nz = np.roll(cx, -1, axis=1), np.roll(cz, -1, axis=1)
    crosses = (cz - NEAR) * (nz - NEAR) < 0
    frac = np.where(crosses, (NEAR - cz) / np.where(crosses, nz - cz, 1.0), 0.0)
    px = np.concatenate([cx, cx + frac * (nx - cx)], axis=1)
    pz = np.concatenate([cz, np.full_like(cz, NEAR)], axis=1)
    valid = np.concatenate([cz >= NEAR, crosses], axis=1)
    z = np.where(valid, pz, np.inf)
    u = CX + FOCAL * px / np.where(valid, pz, 1.0)
    top = CY + FOCAL * (CAM_H - elev - body[:, 2])[:, None] / np.where(valid, pz, 1.0)
    bottom = CY + FOCAL * (CAM_H - elev)[:, None] / np.where(valid, pz, 1.0)
    raw = np.stack(
        [
            np.where(valid, u, np.inf).min(1),
            np.where(valid, top, np.inf).min(1),
            np.where(valid, u, -np.inf).max(1),
            np.where(valid, bottom, -np.inf).max(1),
        ],
        axis=1,
    )
    raw = np.where(np.isfinite(raw), raw, 0.0)
    return raw, z.min(1)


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
    go = np.where(
        turning,
        np.where(yaw > 0, A["TurRht"], A["TurLft"]),
        np.where(
            (cross == "Xing") & ~vehicle,
            A["Xing"],
            np.where(lengthwise, np.where(ahead > 0, A["MovAway"], A["MovTow"]), sideways),
        ),
    )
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
