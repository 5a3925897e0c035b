"""mini-ROAD images and true depth maps of the frames the pipeline uses.

Images are cheap cv2 drawings for figures: sky, pavements, cycle lanes, the road with its
lane lines following the route, agents as filled boxes coloured by class (lights show their
colour). Depth maps are the true relative inverse depth: the ground plane's inverse depth per
image row (zero above the horizon) with every annotated agent painted, far to near, as the
inverse depth of its near face over its box; normalised per frame so the maximum is 1 and
stored as uint16 PNG = round(RID * 65535).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from sglib.core.road_layout import depth_map_path, frame_image_path
from sglib.synth.camera import CAM_H, CX, CY, FOCAL, HEIGHT, WIDTH, Observation
from sglib.synth.vocab import ACTION_BIT as A
from sglib.synth.world import World

KEEP_EVERY = 5  # frames 1, 6, 11, ... (the paper's 5x downsampling) are written
JPEG_QUALITY = 90
#: Depth PNGs: zlib level 1 and no row filter. libpng's default tries every filter on every
#: row, which took 3/4 of the encoding time; unfiltered maps are as small (the ground's rows
#: are constant, agents are flat boxes) and decode ~1.6x faster.
PNG_OPTIONS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]

COLOURS = {
    "Ped": (40, 40, 220),
    "Car": (200, 120, 30),
    "Cyc": (30, 200, 230),
    "Mobike": (160, 60, 160),
    "MedVeh": (60, 160, 60),
    "LarVeh": (30, 90, 140),
    "Bus": (20, 140, 240),
    "EmVeh": (240, 240, 250),
    "TL": (25, 25, 25),
    "OthTL": (70, 70, 70),
}  # BGR
LIGHT_COLOURS = ((A["Red"], (30, 30, 235)), (A["Amber"], (20, 170, 250)), (A["Green"], (60, 200, 40)))
#: (d from, d to, BGR) bands drawn along the route, then lane lines at these offsets.
BANDS = (
    (-7.0, -3.25, (150, 155, 160)),
    (-3.25, -1.75, (90, 90, 150)),
    (-1.75, 5.25, (80, 80, 80)),
    (5.25, 6.75, (90, 90, 150)),
    (6.75, 10.5, (150, 155, 160)),
)
LINES = (-1.75, 1.75, 5.25)
_LOOK = 1.5 * 1.08 ** np.arange(52)  # route samples ahead of the camera, m


def _templates() -> tuple[np.ndarray, np.ndarray]:
    rows = np.arange(HEIGHT, dtype=np.float64) + 0.5
    ground_invd = np.clip(rows - CY, 0.0, None) / (FOCAL * CAM_H)
    depth = np.repeat(ground_invd[:, None], WIDTH, axis=1)
    sky = rows < CY
    t = np.clip(rows / CY, 0, 1)[:, None]
    image = np.where(sky[:, None], (235 - 50 * t) * np.array([1.0, 0.92, 0.75]), np.array([95.0, 120.0, 110.0]))
    return np.repeat(image[:, None, :], WIDTH, axis=1).astype(np.uint8), depth


_IMAGE, _DEPTH = _templates()


def _road_edges(world: World, t: int) -> dict[float, np.ndarray]:
    """Pixel polylines of the lane-band edges ahead of the camera in frame ``t``."""
    px, pz, ph = world.at(world.s[t] + _LOOK)
    cam = world.cam_psi[t]
    offsets = sorted({d for band in BANDS for d in band[:2]} | set(LINES))
    edges = {}
    for d in offsets:
        rx = px + d * np.cos(ph) - world.ego_xz[t, 0]
        rz = pz - d * np.sin(ph) - world.ego_xz[t, 1]
        zc = rx * np.sin(cam) + rz * np.cos(cam)
        ok = zc > 0.5
        u = CX + FOCAL * (rx[ok] * np.cos(cam) - rz[ok] * np.sin(cam)) / zc[ok]
        v = CY + FOCAL * CAM_H / zc[ok]
        edges[d] = np.clip(np.stack([u, v], axis=1), -4000, 4000).astype(np.int32)
    return edges


def render_frame(world: World, obs: Observation, rows: np.ndarray, t: int) -> tuple[np.ndarray, np.ndarray]:
    """The BGR image and the uint16 RID map of frame ``t`` (0-based); ``rows`` index its boxes in ``obs``."""
    image = _IMAGE.copy()
    edges = _road_edges(world, t)
    for d_from, d_to, colour in BANDS:
        near, far = edges[d_from], edges[d_to]
        if len(near) > 1 and len(far) > 1:
            cv2.fillPoly(image, [np.concatenate([near, far[::-1]])], colour)
    for d in LINES:
        if len(edges[d]) > 1:
            cv2.polylines(image, [edges[d]], False, (235, 235, 235), 1)
    depth = _DEPTH.copy()
    order = rows[np.argsort(-obs.z[rows], kind="stable")]
    for i in order:
        x0, y0 = int(np.floor(obs.box[i, 0])), int(np.floor(obs.box[i, 1]))
        x1, y1 = int(np.ceil(obs.box[i, 2])), int(np.ceil(obs.box[i, 3]))
        depth[y0:y1, x0:x1] = 1.0 / obs.z[i]
        agent = world.tracks[obs.track[i]].agent
        cv2.rectangle(image, (x0, y0), (x1 - 1, y1 - 1), COLOURS[agent], -1)
        cv2.rectangle(image, (x0, y0), (x1 - 1, y1 - 1), (20, 20, 20), 1)
        if agent in ("TL", "OthTL"):
            colour = next((c for bit, c in LIGHT_COLOURS if obs.actions[i] & bit), (20, 20, 20))
            radius = max(1, (x1 - x0) // 3)
            cv2.circle(image, ((x0 + x1) // 2, (y0 + y1) // 2), radius, colour, -1)
    rid = depth / depth.max()
    return image, np.round(rid * 65535.0).astype(np.uint16)


def render_video(root: Path, video: str, world: World, obs: Observation) -> int:
    """Write rgb-images/<video>/NNNNN.jpg and depth/<video>/NNNNN.png of frames 1, 6, 11, ...
    (:mod:`sglib.core.road_layout`); returns the count."""
    frame_image_path(root, video, 1).parent.mkdir(parents=True, exist_ok=True)
    depth_map_path(root, video, 1).parent.mkdir(parents=True, exist_ok=True)
    kept = np.arange(0, world.n, KEEP_EVERY)
    first = np.searchsorted(obs.frame, kept)
    last = np.searchsorted(obs.frame, kept, side="right")
    for t, lo, hi in zip(kept, first, last):
        image, rid = render_frame(world, obs, np.arange(lo, hi), int(t))
        cv2.imwrite(str(frame_image_path(root, video, t + 1)), image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        cv2.imwrite(str(depth_map_path(root, video, t + 1)), rid, PNG_OPTIONS)
    return len(kept)
