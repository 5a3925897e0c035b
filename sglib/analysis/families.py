"""The declared families of comparisons (docs/statistics.md, "Declared families"; issue 32).

Every comparison the project words is declared here, before any run: its two sides, its metric
and its windows. A family is one question; Holm's adjustment runs within it
(:func:`sglib.analysis.evidence.adjust_family`) over the declared comparisons that the study's
design ran (a design without URL has no URL comparison), never over a choice made from the values.
:func:`decide` adjusts a family and gives every comparison its verdict.

A side is a method (a mode of :data:`sglib.core.config.MODES`), a reference predictor
(:data:`REFERENCES`, :mod:`sglib.analysis.reference`) or ``<mode>/<explainer>`` (the explainer
run on that method's models, :data:`sglib.analysis.explainers.EXPLAINERS`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from sglib.analysis.evidence import SeedComparison, adjust_family, verdict
from sglib.core.config import MODE_TITLES, MODES

#: The reference predictors the methods are held against (the label-count tree with and
#: without the methods' class weighting).
REFERENCES = ("majority", "continue", "boosted_tree", "boosted_tree_weighted")
REFERENCE_NAMES = {
    "majority": "the majority class",
    "continue": "copying the current action",
    "boosted_tree": "the label-count tree",
    "boosted_tree_weighted": "the class-weighted label-count tree",
    "chance": "chance (the share of training windows with that action)",
}
EXPLAINER_TITLES = {
    "sagpool": "SAGPool x attention",
    "sagpool_frame": "SAGPool (per frame)",
    "gnnexplainer": "GNNExplainer",
    "integrated_gradients": "Integrated Gradients",
    "nearest": "nearest first",
    "random": "random",
}
#: The explainers that read the model, and the two that do not (chance and a distance heuristic).
MODEL_EXPLAINERS = ("sagpool", "sagpool_frame", "gnnexplainer", "integrated_gradients")
CHANCE = ("random", "nearest")
OTHER_METHODS = tuple(m for m in MODES if m != "pf")
#: How many nearest training windows the embedding family scores (:data:`FAMILIES` ``embedding_neighbours``).
NEIGHBOURS = 10
METRICS = {
    "weighted_f1": "weighted F1",
    "auroc": "AUROC against the causes of the true next action",
    "neighbours": f"the share of a validation window's {NEIGHBOURS} nearest training windows with its next action",
    "sensitivity": "the share of removals where the prediction changes",
    "specificity": "the share of removals where the prediction stays",
    "world_auroc": "AUROC of the removed agents whose removal changes the world's action",
    "effect_rank": "Spearman correlation of the removed agents' rank with the model's change",
}
WINDOWS = {
    "all": "on all windows",
    "transition": "on transition windows",
    "cause_removals": "on cause removals that change the world's action",
    "neutral_removals": "on removals that change nothing in the world",
    "interventions": "on the drawn interventions",
}
#: The kinds of intervention (sglib.synth.interventions.KINDS) and the cells of the counterfactual families.
INTERVENTION_KINDS = ("causes", "decoys", "background")


@dataclass(frozen=True)
class Family:
    """One question: ``pairs`` (a, b) compared on ``metric`` (a key of :data:`METRICS`) over the
    ``subset`` of windows (a key of :data:`WINDOWS`); ``per_cell``: the pairs are asked again in
    every cell of the study's declared grid (the SSL map's levels x label fractions x samplings)."""

    title: str
    metric: str
    subset: str
    pairs: tuple[tuple[str, str], ...]
    per_cell: bool = False


def _versus(sides, others) -> tuple[tuple[str, str], ...]:
    return tuple((a, b) for a in sides for b in others if a != b)


#: Every explainer of every method (and nearest first) against random and nearest first.
_EXPLAINER_CHANCE = tuple(
    (f"{m}/{e}", f"{m}/{c}") for m in MODES for e in (*MODEL_EXPLAINERS, "nearest") for c in CHANCE if e != c
)

FAMILIES = {
    "headline": Family(
        "PF against each other method (paper, Table I)", "weighted_f1", "all", _versus(("pf",), OTHER_METHODS)
    ),
    "headline_transitions": Family(
        "PF against each other method on transitions", "weighted_f1", "transition", _versus(("pf",), OTHER_METHODS)
    ),
    "paper_pairs": Family(
        "URL against each supervised baseline; Baseline (Aug.) against Baseline (No Aug.) (paper, Table I)",
        "weighted_f1",
        "all",
        (("url", "baseline_no_aug"), ("url", "baseline_aug"), ("baseline_aug", "baseline_no_aug")),
    ),
    "references": Family(
        "every method against every reference predictor", "weighted_f1", "all", _versus(MODES, REFERENCES)
    ),
    "references_transitions": Family(
        "every method against every reference predictor on transitions",
        "weighted_f1",
        "transition",
        _versus(MODES, REFERENCES),
    ),
    "ssl_map": Family(
        "PF against Baseline (No Aug.) in every cell of the SSL map",
        "weighted_f1",
        "all",
        (("pf", "baseline_no_aug"),),
        per_cell=True,
    ),
    "ssl_map_transitions": Family(
        "PF against Baseline (No Aug.) in every cell of the SSL map, on transitions",
        "weighted_f1",
        "transition",
        (("pf", "baseline_no_aug"),),
        per_cell=True,
    ),
    "explainers_chance": Family(
        "every explainer of every method against random and nearest first",
        "auroc",
        "all",
        _EXPLAINER_CHANCE,
    ),
    "explainers_paper": Family(
        "SAGPool x attention against GNNExplainer per method; PF against Baseline (No Aug.) per model explainer",
        "auroc",
        "all",
        tuple((f"{m}/sagpool", f"{m}/gnnexplainer") for m in MODES)
        + tuple((f"pf/{e}", f"baseline_no_aug/{e}") for e in MODEL_EXPLAINERS),
    ),
    "counterfactual_sensitivity": Family(
        "PF against each other method: does the prediction change where the world's action does?",
        "sensitivity",
        "cause_removals",
        _versus(("pf",), OTHER_METHODS),
    ),
    "counterfactual_specificity": Family(
        "PF against each other method: does the prediction stay where the world's action does, per kind of removal?",
        "specificity",
        "neutral_removals",
        _versus(("pf",), OTHER_METHODS),
        per_cell=True,
    ),
    "counterfactual_explainers_world": Family(
        "every explainer of every method against random and nearest first, held to the world's causes",
        "world_auroc",
        "cause_removals",
        _EXPLAINER_CHANCE,
    ),
    "counterfactual_explainers_model": Family(
        "every explainer of every method against random and nearest first, held to the model's change, per kind",
        "effect_rank",
        "interventions",
        _EXPLAINER_CHANCE,
        per_cell=True,
    ),
    "embedding_neighbours": Family(
        "every method's embedding: the next action of a window's nearest training windows against chance "
        "(paper, Results: Similar Scene Retrieval)",
        "neighbours",
        "all",
        _versus(MODES, ("chance",)),
    ),
}


def declared(family: str, cells=()) -> list[tuple[str, str, str]]:
    """The comparisons (a, b, cell) of ``family`` in declaration order; ``cells``: the cells of
    the study's declared grid for a ``per_cell`` family (else one cell, "")."""
    spec = FAMILIES[family]
    return [(a, b, cell) for cell in (cells if spec.per_cell else ("",)) for a, b in spec.pairs]


def _title(side: str) -> str:
    return MODE_TITLES.get(side) or REFERENCE_NAMES.get(side) or EXPLAINER_TITLES[side]


def describe(a: str, b: str) -> tuple[str, str, str]:
    """(name of a, name of b, context) of a comparison: explainers of one method are named by
    the explainer ("for PF"), one explainer on two methods by the method ("with GNNExplainer
    explanations")."""
    if "/" not in a:
        return _title(a), _title(b), ""
    (mode_a, explainer_a), (mode_b, explainer_b) = a.split("/"), b.split("/")
    if mode_a == mode_b:
        return _title(explainer_a), _title(explainer_b), f"for {_title(mode_a)}"
    return _title(mode_a), _title(mode_b), f"with {_title(explainer_a)} explanations"


#: The splits a family is decided on, and how a comparison's place and family name say it.
SPLITS = {"validation": "", "test": "of the test split"}


def split_family(family: str, split: str) -> str:
    """The name a family's rows carry on ``split``: the family itself on validation, else ``<family> (test split)``."""
    return family if split == "validation" else f"{family} ({split} split)"


def decide(
    family: str,
    compared: Mapping[tuple[str, str, str], SeedComparison],
    floor: float,
    margin: float | None = None,
    cells=(),
    split: str = "validation",
) -> list[dict]:
    """Adjust the comparisons of ``family`` (``compared``: (a, b, cell) -> its
    :func:`~sglib.analysis.evidence.seed_comparison`, for the declared comparisons the design
    ran) within the family and give each its verdict under ``floor`` and ``margin`` (default: the
    floor; docs/statistics.md, "The noise floor and the margin"). One row per comparison, in
    declaration order, with the keys :func:`~sglib.analysis.evidence.findings_markdown` reads;
    a comparison not declared is an error."""
    spec, keys = FAMILIES[family], declared(family, cells)
    if unknown := set(compared) - set(keys):
        raise ValueError(f"family {family!r} does not declare {sorted(unknown)}")
    keys = [k for k in keys if k in compared]
    margin = floor if margin is None else margin
    rows = []
    for (a, b, cell), c in zip(keys, adjust_family([compared[k] for k in keys])):
        name_a, name_b, context = describe(a, b)
        where = " ".join(w for w in (WINDOWS[spec.subset], SPLITS[split], context, cell) if w)
        rows.append(
            {
                "family": split_family(family, split),
                "split": split,
                "a": a,
                "b": b,
                "cell": cell,
                "name_a": name_a,
                "name_b": name_b,
                "metric": METRICS[spec.metric],
                "where": where,
                "comparison": c,
                "floor": floor,
                "margin": margin,
                "verdict": verdict(c, floor, margin),
            }
        )
    return rows
