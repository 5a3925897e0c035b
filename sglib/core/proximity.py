"""Proximity classes from relative inverse depth (RID), the paper's depth table.

RID is the monocular depth network's relative inverse depth, normalised per frame to
[0, 1] (1 = closest). A box's RID is the median RID inside it; the paper's thresholds
map it to a rough metric range (Data Preprocessing, the RID-to-proximity table):

    RID 0 - 0.15    > 10 m    visible
    RID 0.16 - 0.30 5 - 10 m  near
    RID 0.31 - 1.0  0 - 5 m   near_collision
"""

from __future__ import annotations

import numpy as np

PROXIMITY_CLASSES = ("visible", "near", "near_collision")
VISIBLE, NEAR, NEAR_COLLISION = 0, 1, 2
NUM_PROXIMITY = len(PROXIMITY_CLASSES)

#: Upper RID bound (inclusive) of ``visible`` and ``near``; above is ``near_collision``.
RID_THRESHOLDS = (0.15, 0.30)

#: The paper's table, as rows (RID range, depth in metres, proximity) for notebook 01.
RID_TABLE = (
    ("0 - 0.15", "> 10", "visible"),
    ("0.16 - 0.30", "5 - 10", "near"),
    ("0.31 - 1.0", "0 - 5", "near_collision"),
)


def proximity_from_rid(rid: np.ndarray) -> np.ndarray:
    """Map RID values to proximity class ids: <=0.15 visible, <=0.30 near, else near_collision.

    The thresholds are compared in the input's float precision, so a float32 RID of 0.15
    (stored as 0.15000000596...) is still ``visible``.
    """
    rid = np.asarray(rid)
    if not np.issubdtype(rid.dtype, np.floating):
        rid = rid.astype(np.float64)
    return np.searchsorted(np.asarray(RID_THRESHOLDS, dtype=rid.dtype), rid, side="left").astype(np.int64)
