"""The declared graph of results: every kind of result sglib makes, declared once.

Each :class:`Result` says what produces it (a dotted name, resolved only when it is run),
what its key covers, where it is kept (``committed`` in git, the machine's ``cache``, or
``discarded``) and which results it reads. ``sglib reproduce`` (which studies a notebook
needs, which notebooks wait for the dataset, which start first), the training planner
(which studies exist, which models a stale report must have back), the keep policy of
checkpoints (:func:`checkpoint_home`) and ``sglib status`` are derived from :data:`RESULTS`;
no other module lists what depends on what (docs/architecture.md, "The declared graph").

A small declared registry rather than an engine (Snakemake, doit): the pipeline's
scheduling already lives in the process pool of :mod:`sglib.runs.execution.runner`, and
its keys are content digests that an engine's file timestamps would not replace. The graph
sits in the store's stage, the lowest that reads it (the keep policy), and names producers
of later stages as strings, so declaring a result imports nothing.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from sglib.core.config import MODES

KINDS = ("dataset", "runs", "checkpoints", "report", "tables", "figures", "notebook")
PLACES = ("committed", "cache", "discarded")


@dataclass(frozen=True)
class Result:
    """One kind of result: ``name`` (``study:seeds``, ``report:groundtruth``, ``notebook:15``),
    its ``kind`` (:data:`KINDS`), its producer, what its key covers, where it is ``kept``
    (:data:`PLACES`) and the results it ``reads``. A checkpoint result also says which runs'
    models it holds (``holds(run_name, run_kind)``); a report, the models it loads when it is
    computed again (``models``: ``"paper"`` for the seed-0 runs, ``"seeds"`` for every seed,
    ``"stale"`` for the runs whose part of it is stale) and whether ``sglib reproduce`` computes it
    once before the notebooks that read it start (``before_notebooks``: several read it)."""

    name: str
    kind: str
    producer: str
    key: str
    kept: str
    reads: tuple[str, ...] = ()
    holds: Callable[[str, str | None], bool] | None = None
    models: str | None = None
    before_notebooks: bool = False

    def resolve(self):
        """The producing function (imported now)."""
        module, _, function = self.producer.rpartition(".")
        return getattr(importlib.import_module(module), function)


def _paper_model(name: str, kind: str | None) -> bool:
    """The pretraining and the four methods under their seed-0 names (the paper's runs)."""
    return name in ("pretrain", *MODES)


def _seed_model(name: str, kind: str | None) -> bool:
    """One of the four methods on a seed other than 0 (``<mode>-seedN``)."""
    base, _, seed = name.rpartition("-seed")
    return base in MODES and seed.isdigit()


def _pretraining(name: str, kind: str | None) -> bool:
    return kind == "pretrain"


def _study_model(name: str, kind: str | None) -> bool:
    """A downstream run of the SSL map or the label-efficiency study (their test predictions read it)."""
    return kind == "downstream" and name.startswith(("sslmap-", "labels-"))


def _notebook(stem: str, *reads: str) -> Result:
    """The numbered notebook ``stem`` (``01_data_and_depth``): executed again each time, its output committed."""
    return Result(
        f"notebook:{stem[:2]}", "notebook", f"notebooks/{stem}.ipynb", "none: executed again", "committed", reads
    )


_RUN_KEY = "its data, the config sections it uses, its seed, its code and (PF, URL) its pretraining's key"
_TEST_KEY = "per run: its identity and the test split's recipe; per level: the training data's key and the recipe"
_REPORT_KEY = "the identity of every run it reads (name, key, digest of predictions.npz) and its parameters"

#: Every result, producers before readers. Studies are the groups of runs a notebook needs.
RESULTS: tuple[Result, ...] = (
    Result(
        "dataset",
        "dataset",
        "sglib.data.dataset.load_sequences",
        "mini-ROAD: its generator's code and seed; ROAD: its annotation and depth digests; the graph config",
        "cache",
    ),
    Result("study:pretrain", "runs", "sglib.runs.studies.plan.plan_pretraining", _RUN_KEY, "committed", ("dataset",)),
    Result("study:seeds", "runs", "sglib.runs.studies.designs.plan_seeds", _RUN_KEY, "committed", ("dataset",)),
    Result("study:ablations", "runs", "sglib.runs.studies.ablations.plan", _RUN_KEY, "committed", ("dataset",)),
    Result(
        "study:label_efficiency",
        "runs",
        "sglib.runs.studies.designs.plan_label_efficiency",
        _RUN_KEY,
        "committed",
        ("dataset",),
    ),
    Result(
        "study:video_split", "runs", "sglib.runs.studies.designs.plan_video_split", _RUN_KEY, "committed", ("dataset",)
    ),
    Result(
        "study:sweep",
        "runs",
        "sglib.runs.studies.plan.plan_sweep",
        "each trial's run key and the sampler's seed",
        "committed",
        ("dataset",),
    ),
    Result("study:ssl_map", "runs", "sglib.runs.studies.ssl_map.plan", _RUN_KEY, "committed", ("dataset",)),
    Result(
        "checkpoint:paper",
        "checkpoints",
        "sglib.runs.execution.experiments.paper_runs",
        "its run's key",
        "committed",
        ("study:seeds",),
        holds=_paper_model,
    ),
    Result(
        "checkpoint:seeds",
        "checkpoints",
        "sglib.runs.execution.experiments.downstream",
        "its run's key",
        "cache",
        ("study:seeds",),
        holds=_seed_model,
    ),
    Result(
        "checkpoint:pretraining",
        "checkpoints",
        "sglib.runs.execution.experiments.pretrain",
        "its run's key",
        "cache",
        ("dataset",),
        holds=_pretraining,
    ),
    Result(
        "checkpoint:studies",
        "checkpoints",
        "sglib.runs.studies.ssl_map.plan",
        "its run's key",
        "cache",
        ("study:ssl_map",),
        holds=_study_model,
    ),
    Result(
        "report:test_split",
        "report",
        "sglib.runs.reports.held_out.test_predictions",
        _TEST_KEY,
        "committed",
        ("study:seeds", "checkpoint:paper", "checkpoint:seeds", "dataset"),
        models="stale",
        before_notebooks=True,
    ),
    Result(
        "report:test_split_ssl_map",
        "report",
        "sglib.runs.reports.held_out_ssl_map.test_predictions",
        _TEST_KEY,
        "committed",
        ("study:ssl_map", "checkpoint:studies", "dataset"),
        models="stale",
        before_notebooks=True,
    ),
    Result(
        "report:references",
        "report",
        "sglib.runs.studies.references.validation_references",
        "the training data's key, the split's settings and the seed",
        "committed",
        ("dataset",),
        before_notebooks=True,
    ),
    Result(
        "report:counterfactual",
        "report",
        "sglib.runs.reports.counterfactual_scenes.counterfactual_scenes",
        f"{_REPORT_KEY}, and the recipe of the test split and of its counterfactual scenes",
        "committed",
        ("study:seeds", "checkpoint:paper", "checkpoint:seeds", "dataset"),
        models="seeds",
    ),
    Result(
        "report:fidelity",
        "report",
        "sglib.runs.reports.explanation_report.explanation_report",
        _REPORT_KEY,
        "committed",
        ("study:seeds", "checkpoint:paper", "dataset"),
        models="paper",
    ),
    Result(
        "report:groundtruth",
        "report",
        "sglib.runs.reports.explanation_truth.explanation_truth",
        f"{_REPORT_KEY}, and the digest of causes.json",
        "committed",
        ("study:seeds", "checkpoint:paper", "checkpoint:seeds", "dataset"),
        models="seeds",
    ),
    Result(
        "report:proximity_confusion",
        "report",
        "sglib.runs.reports.proximity_confusion.proximity_confusion",
        "the dataset's key and the data code",
        "committed",
        ("dataset",),
    ),
    Result(
        "tables",
        "tables",
        "sglib.report.tables",
        "none: rewritten from the results they show",
        "committed",
        ("study:seeds",),
    ),
    Result(
        "figures",
        "figures",
        "sglib.report.figures",
        "none: redrawn from the results they show",
        "committed",
        ("study:seeds",),
    ),
    _notebook("01_data_and_depth", "dataset", "report:proximity_confusion"),
    _notebook("02_graph_building", "dataset"),
    _notebook("03_encoder", "dataset"),
    _notebook("04_pretraining", "study:pretrain", "dataset"),
    _notebook("05_pf_url_baselines", "study:seeds", "report:test_split", "report:references"),
    _notebook("06_confusion_matrices", "study:seeds"),
    _notebook("07_umap", "study:seeds"),
    _notebook("08_attention_figures", "study:seeds", "dataset"),
    _notebook("09_explanation_metrics", "report:fidelity"),
    _notebook("10_retrieval", "study:seeds", "dataset"),
    _notebook("11_ablations", "study:ablations"),
    _notebook("12_label_efficiency", "study:label_efficiency"),
    _notebook("13_seeds_and_splits", "study:seeds", "study:video_split", "dataset"),
    _notebook("14_sweep", "study:sweep", "dataset"),
    _notebook("15_explanations_vs_ground_truth", "report:groundtruth", "dataset"),
    _notebook("16_where_ssl_helps", "study:ssl_map", "report:test_split", "report:test_split_ssl_map"),
    _notebook("17_counterfactual_scenes", "report:counterfactual", "report:test_split"),
)

BY_NAME = {result.name: result for result in RESULTS}


def _closure(names) -> list[str]:
    """``names`` and every result they read, directly or not, each once (readers first)."""
    seen: dict[str, None] = {}
    todo = list(names)
    while todo:
        name = todo.pop(0)
        if name not in seen:
            seen[name] = None
            todo.extend(BY_NAME[name].reads)
    return list(seen)


def notebook_result(number: str) -> Result:
    """The declared notebook ``number`` (``"05"``); an undeclared notebook is an error."""
    try:
        return BY_NAME[f"notebook:{number}"]
    except KeyError:
        raise KeyError(f"notebook {number} is not declared in sglib.runs.store.graph.RESULTS") from None


def studies() -> dict[str, Result]:
    """Study name -> its declared result, in declaration order (the planning order)."""
    return {r.name.split(":", 1)[1]: r for r in RESULTS if r.name.startswith("study:")}


def studies_of(numbers) -> list[str]:
    """The studies the notebooks ``numbers`` need, directly or through a report, in planning order."""
    needed = set(_closure(f"notebook:{n}" for n in numbers if f"notebook:{n}" in BY_NAME))
    return [name for name, result in studies().items() if result.name in needed]


def reports_of(numbers) -> list[Result]:
    """The reports the notebooks ``numbers`` read."""
    needed = set(_closure(f"notebook:{n}" for n in numbers if f"notebook:{n}" in BY_NAME))
    return [r for r in RESULTS if r.kind == "report" and r.name in needed]


def reads_dataset(number: str) -> bool:
    """Whether notebook ``number`` itself loads the dataset (it then waits for the build)."""
    return "dataset" in notebook_result(number).reads


def loads_models(number: str) -> bool:
    """Whether notebook ``number`` reads a report that loads models (its slowest case)."""
    return any(BY_NAME[r].models for r in notebook_result(number).reads if r in BY_NAME)


def checkpoint_home(name: str, kind: str | None) -> str:
    """Where the checkpoint of run ``name`` (of key kind ``kind``) is kept: the place of the
    first checkpoint result that holds it, else ``discarded`` (nothing reads it)."""
    for result in RESULTS:
        if result.holds is not None and result.holds(name, kind):
            return result.kept
    return "discarded"
