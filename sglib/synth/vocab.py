"""The ROAD label vocabularies that mini-ROAD writes (docs/road_format.md, "The reduced label lists").

Reduced lists are ROAD's exactly; full lists follow what docs/road_format.md verified (SmalVeh at
agent index 4; Rev, MovRht, MovLft among the 22 actions; the 12 locations first). The tail
of the location list and of the AV-action list is unverified in ROAD and made up here.
Duplex (agent-action) and triplet (agent-action-location) lists are built from what each
agent class may do and where it may be (:data:`AGENT_ACTIONS`, :data:`AGENT_LOCS`).

Labels of a box are carried as bit masks over the FULL lists (bit i = full id i), so a box's
actions and locations are one integer each while simulating.
"""

from __future__ import annotations

AGENT_LABELS = ["Ped", "Car", "Cyc", "Mobike", "MedVeh", "LarVeh", "Bus", "EmVeh", "TL", "OthTL"]
ALL_AGENT_LABELS = ["Ped", "Car", "Cyc", "Mobike", "SmalVeh", "MedVeh", "LarVeh", "Bus", "EmVeh", "TL", "OthTL"]
ACTION_LABELS = [
    "Red",
    "Amber",
    "Green",
    "MovAway",
    "MovTow",
    "Mov",
    "Brake",
    "Stop",
    "IncatLft",
    "IncatRht",
    "HazLit",
    "TurLft",
    "TurRht",
    "Ovtak",
    "Wait2X",
    "XingFmLft",
    "XingFmRht",
    "Xing",
    "PushObj",
]
ALL_ACTION_LABELS = [
    "Red",
    "Amber",
    "Green",
    "MovAway",
    "MovTow",
    "Mov",
    "Rev",
    "Brake",
    "Stop",
    "IncatLft",
    "IncatRht",
    "HazLit",
    "TurLft",
    "TurRht",
    "MovRht",
    "MovLft",
    "Ovtak",
    "Wait2X",
    "XingFmLft",
    "XingFmRht",
    "Xing",
    "PushObj",
]
LOC_LABELS = [
    "VehLane",
    "OutgoLane",
    "OutgoCycLane",
    "IncomLane",
    "IncomCycLane",
    "Pav",
    "LftPav",
    "RhtPav",
    "Jun",
    "xing",
    "BusStop",
    "parking",
]
ALL_LOC_LABELS = LOC_LABELS + ["OutgoBusLane", "IncomBusLane", "LftParking", "RhtParking"]
AV_ACTION_LABELS = ["AV-Stop", "AV-Mov", "AV-TurRht", "AV-TurLft", "AV-MovRht", "AV-MovLft", "AV-Ovtak"]
ALL_AV_ACTION_LABELS = AV_ACTION_LABELS + ["AV-Rev"]
LABEL_TYPES = ["agent", "action", "loc", "duplex", "triplet"]

_VEHICLE_ACTIONS = [
    "MovAway",
    "MovTow",
    "Rev",
    "Brake",
    "Stop",
    "IncatLft",
    "IncatRht",
    "HazLit",
    "TurLft",
    "TurRht",
    "MovRht",
    "MovLft",
    "Ovtak",
    "XingFmLft",
    "XingFmRht",
]
_VEHICLE_LOCS = [
    "VehLane",
    "OutgoLane",
    "OutgoCycLane",
    "IncomLane",
    "IncomCycLane",
    "Jun",
    "BusStop",
    "parking",
    "OutgoBusLane",
    "IncomBusLane",
]
_LIGHT_ACTIONS = ["Red", "Amber", "Green"]

#: What each agent class may do (full action names).
AGENT_ACTIONS = {
    "Ped": ["MovAway", "MovTow", "Mov", "Stop", "Wait2X", "XingFmLft", "XingFmRht", "Xing", "PushObj"],
    "Car": _VEHICLE_ACTIONS,
    "Cyc": [
        "MovAway",
        "MovTow",
        "Brake",
        "Stop",
        "TurLft",
        "TurRht",
        "MovRht",
        "MovLft",
        "Ovtak",
        "XingFmLft",
        "XingFmRht",
        "Wait2X",
    ],
    "Mobike": _VEHICLE_ACTIONS,
    "MedVeh": _VEHICLE_ACTIONS,
    "LarVeh": _VEHICLE_ACTIONS,
    "Bus": _VEHICLE_ACTIONS,
    "EmVeh": _VEHICLE_ACTIONS,
    "TL": _LIGHT_ACTIONS,
    "OthTL": _LIGHT_ACTIONS,
}

#: Where each agent class may be (full location names); lights carry no location, as in ROAD.
AGENT_LOCS = {
    "Ped": [
        "VehLane",
        "OutgoCycLane",
        "IncomLane",
        "IncomCycLane",
        "Pav",
        "LftPav",
        "RhtPav",
        "Jun",
        "xing",
        "BusStop",
        "parking",
    ],
    "Car": _VEHICLE_LOCS,
    "Cyc": ["VehLane", "OutgoLane", "OutgoCycLane", "IncomLane", "IncomCycLane", "LftPav", "RhtPav", "Jun", "xing"],
    "Mobike": _VEHICLE_LOCS,
    "MedVeh": _VEHICLE_LOCS,
    "LarVeh": _VEHICLE_LOCS,
    "Bus": _VEHICLE_LOCS,
    "EmVeh": _VEHICLE_LOCS,
    "TL": [],
    "OthTL": [],
}

AGENT_ID = {name: ALL_AGENT_LABELS.index(name) for name in AGENT_LABELS}
ACTION_BIT = {name: 1 << i for i, name in enumerate(ALL_ACTION_LABELS)}
LOC_BIT = {name: 1 << i for i, name in enumerate(ALL_LOC_LABELS)}


def bits(names, table) -> int:
    """The bit mask of ``names`` in ``table`` (ACTION_BIT or LOC_BIT)."""
    mask = 0
    for name in names:
        mask |= table[name]
    return mask


def ids_of(mask: int) -> list[int]:
    """The full-list ids set in a bit mask, ascending."""
    out, i = [], 0
    while mask:
        if mask & 1:
            out.append(i)
        mask >>= 1
        i += 1
    return out


def _duplex_names() -> list[str]:
    return [f"{a}-{c}" for a in AGENT_LABELS for c in ALL_ACTION_LABELS if c in AGENT_ACTIONS[a]]


def _triplet_names() -> list[str]:
    return [
        f"{a}-{c}-{loc}"
        for a in AGENT_LABELS
        for c in ALL_ACTION_LABELS
        if c in AGENT_ACTIONS[a]
        for loc in ALL_LOC_LABELS
        if loc in AGENT_LOCS[a]
    ]


ALL_DUPLEX_LABELS = _duplex_names()
ALL_TRIPLET_LABELS = _triplet_names()
DUPLEX_ID = {name: i for i, name in enumerate(ALL_DUPLEX_LABELS)}
TRIPLET_ID = {name: i for i, name in enumerate(ALL_TRIPLET_LABELS)}


def _reduced(names: list[str]) -> list[str]:
    """Names whose every part is in the reduced agent/action/location lists."""
    reduced = (AGENT_LABELS, ACTION_LABELS, LOC_LABELS)
    return [n for n in names if all(part in lst for part, lst in zip(n.split("-"), reduced))]


DUPLEX_LABELS = _reduced(ALL_DUPLEX_LABELS)
TRIPLET_LABELS = _reduced(ALL_TRIPLET_LABELS)


def header() -> dict:
    """Every top-level key of a ROAD annotation file except ``db``, in ROAD's order."""
    reduced = (AGENT_LABELS, ACTION_LABELS, LOC_LABELS)
    childs = {
        kind: [[lst.index(part) for part, lst in zip(n.split("-"), reduced)] for n in names]
        for kind, names in (("duplex", DUPLEX_LABELS), ("triplet", TRIPLET_LABELS))
    }
    return {
        "label_types": LABEL_TYPES,
        "all_input_labels": ALL_AGENT_LABELS + ALL_ACTION_LABELS + ALL_LOC_LABELS + ALL_AV_ACTION_LABELS,
        "agent_labels": AGENT_LABELS,
        "all_agent_labels": ALL_AGENT_LABELS,
        "action_labels": ACTION_LABELS,
        "all_action_labels": ALL_ACTION_LABELS,
        "loc_labels": LOC_LABELS,
        "all_loc_labels": ALL_LOC_LABELS,
        "duplex_labels": DUPLEX_LABELS,
        "all_duplex_labels": ALL_DUPLEX_LABELS,
        "triplet_labels": TRIPLET_LABELS,
        "all_triplet_labels": ALL_TRIPLET_LABELS,
        "av_action_labels": AV_ACTION_LABELS,
        "all_av_action_labels": ALL_AV_ACTION_LABELS,
        "duplex_childs": childs["duplex"],
        "triplet_childs": childs["triplet"],
    }
