"""``sglib status``: every run folder of a results store as fresh, stale or missing, and the
folders a killed training left (leftover), without training, loading a dataset or generating
mini-ROAD (its runs are keyed by its recipe).

A run's config.json holds its key and the key's inputs (dataset digest, data file digests,
code fingerprint, seed, pretrained key). Status recomputes only the cheap parts (cached
file digests, the code fingerprint) and names the first input that changed.
"""

from __future__ import annotations

import json
from pathlib import Path

from sglib.core import config as cfg
from sglib.core.cache import Cache
from sglib.core.fingerprint import code_fingerprint
from sglib.data.dataset import data_inputs
from sglib.runs.store import keys, results

SECTIONS = {
    "data": cfg.DataConfig,
    "graph": cfg.GraphConfig,
    "model": cfg.ModelConfig,
    "pretrain": cfg.PretrainConfig,
    "downstream": cfg.DownstreamConfig,
    "trainer": cfg.TrainerConfig,
}
KEYED = {
    "pretrain": ("data", "graph", "model", "pretrain", "seed"),
    "downstream": ("data", "graph", "model", "downstream", "pretrain", "seed"),
}


def config_from_dict(saved: dict) -> cfg.Config:
    return cfg.Config(
        profile=saved.get("profile", "paper"),
        seed=saved.get("seed", 0),
        **{k: cfg.section_from_dict(c, saved.get(k, {})) for k, c in SECTIONS.items()},
    )


def _key_of(config: cfg.Config, inputs: dict, saved: dict) -> str:
    if inputs["kind"] == "pretrain":
        return keys.pretrain_key(config, inputs["dataset"], inputs["code"])
    return keys.downstream_key(config, inputs["dataset"], inputs["code"], saved["mode"], inputs.get("pretrained_key"))


def run_status(
    folder: Path, cache: Cache, expected: cfg.Config | None = None, seen: dict | None = None
) -> tuple[str, str]:
    """(state, reason) of one run folder: fresh, stale (naming the changed input) or incomplete."""
    try:
        saved = json.loads((folder / results.CONFIG).read_text())
    except (OSError, ValueError):
        return "stale", "no readable config.json"
    if not (folder / results.MARKER).is_file():
        return "stale", "incomplete (no metrics.json)"
    inputs = saved.get("key_inputs")
    if not inputs:
        return "stale", "key inputs not recorded (trained before content-addressed keys)"
    config = config_from_dict(saved)
    if _key_of(config, inputs, saved) != saved.get("key"):
        return "stale", "config (key does not match its recorded inputs)"
    if expected is not None:
        want = json.loads(json.dumps(expected.to_dict(), default=str))  # tuples as saved (lists)
        changed = [s for s in KEYED[inputs["kind"]] if want.get(s) != saved.get(s)]
        if changed:
            return "stale", f"config ({', '.join(changed)} differ from the profile's)"
    now = data_inputs(config, cache, build=True)  # real ROAD: the digests; mini-ROAD: its recipe
    if now["dataset"] != inputs["dataset"]:
        part = "annotations" if now["annotations"] != inputs["data"].get("annotations") else "depth"
        return "stale", f"data ({part} changed)"
    if code_fingerprint(inputs["kind"]) != inputs["code"]:
        return "stale", f"code (sources of {inputs['kind']} runs changed)"
    pretrained = saved.get("pretrained")
    if pretrained:
        try:
            key = json.loads((folder.parent / pretrained / results.CONFIG).read_text()).get("key")
        except (OSError, ValueError):
            key = None
        if key != inputs.get("pretrained_key"):
            return "stale", f"pretrained run {pretrained} changed"
        if seen is not None and seen.get(pretrained, ("fresh",))[0] != "fresh":
            return "stale", f"pretrained run {pretrained} is stale"
    return "fresh", ""


def status(store: results.ResultsStore, planned: dict[str, cfg.Config], profile: str = "paper") -> list[dict]:
    """One entry per run folder of ``store`` (and per planned but missing run), pretraining
    first, then one per folder a dead training left (:meth:`ResultsStore.leftovers`); the
    ``planned`` runs (name -> config: those the profile's studies plan,
    :func:`sglib.runs.studies.plan.planned_configs`) are also checked against their config."""
    root = store.root
    folders = (
        sorted(
            (
                p
                for p in root.iterdir()
                if p.is_dir()
                and (p / results.CONFIG).is_file()
                and results.STAGING not in p.name
                and results.TRASH not in p.name
            ),
            key=lambda p: ("pretrain" not in p.name, p.name),
        )
        if root.is_dir()
        else []
    )
    seen: dict[str, tuple[str, str]] = {}
    for folder in folders:
        seen[folder.name] = run_status(folder, store.cache, planned.get(folder.name), seen)
    rows = [{"run": n, "state": s, "reason": r} for n, (s, r) in sorted(seen.items())]
    rows += [
        {"run": n, "state": "missing", "reason": f"planned by the {profile} profile's notebooks"}
        for n in planned
        if n not in seen
    ]
    rows += [
        {
            "run": p.name,
            "state": "leftover",
            "reason": "left by a killed training; the next training of the run removes it",
        }
        for p in store.leftovers()
    ]
    return rows
