"""sglib benchmark suite: prints one JSON object.

    .venv/bin/python benchmarks/run.py [--profile paper|smoke] [--rounds 3] [--output benchmarks/results.json]

- pretraining throughput (sequences/s; forward + backward of two augmented views of a
  batch of 256) of the batched encoder and of the same model fed one sequence at a time
  (the roadscene2vec training scheme), measured alternately in one process, and their ratio;
- scene-graph building (frames/s) from the parsed annotations of the profile's dataset
  to the cached graph store, over every annotated frame; JSON load and parse on their own;
- latency of explaining one sequence (forward + node and temporal attention) on CPU;
- the study runner: one grid of independent trainings, serial and on 2 workers;
- ``sglib depth``'s engine (frames/s end to end: JPEG decode and DPT preprocessing in 2
  loader workers, forward, post-processing, shard writes) against the model's forward alone
  on the same batches, with a small random DPT on 1280x960 frames;
- peak resident memory of each benchmark, each run in a fresh process.

With ``--only``, the other sections (and the machine they were measured on) of an existing
``--output`` file are kept; each section names its profile where it is not the file's.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from sglib.core.cache import Cache


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _dataset(profile: str):
    from sglib.core.config import profile_config
    from sglib.data.dataset import load_sequences

    config = profile_config(profile)
    return config, load_sequences(config, Cache.from_environment())


def bench_pretraining(profile: str, rounds: int, threads: int, batch_size: int = 256) -> dict:
    """Batched vs one-sequence-at-a-time pretraining steps, alternated round by round."""
    import torch

    from sglib.data.augment import augment
    from sglib.learn.losses import info_nce
    from sglib.models import split_sequences
    from sglib.learn.modules import ContrastivePretraining

    config, ds = _dataset(profile)
    torch.manual_seed(0)
    torch.set_num_threads(threads)
    module = ContrastivePretraining(
        ds.num_features, ds.store.num_relations, asdict(config.model), asdict(config.pretrain)
    )
    optimiser = torch.optim.Adam(module.parameters(), lr=1e-3)
    batch = ds.collate(list(range(min(batch_size, len(ds)))))
    generator = torch.Generator().manual_seed(0)
    p = config.pretrain

    def views():
        return [
            augment(batch, node_drop=p.node_drop, proximity_shift=p.proximity_shift, generator=generator)
            for _ in range(2)
        ]

    def batched_step():
        optimiser.zero_grad()
        z1, z2 = (module.projection(module.encoder(v).context) for v in views())
        info_nce(z1, z2, p.tau).backward()
        optimiser.step()

    def sequential_step():
        optimiser.zero_grad()
        z1, z2 = (
            module.projection(torch.cat([module.encoder(s).context for s in split_sequences(v)])) for v in views()
        )
        info_nce(z1, z2, p.tau).backward()
        optimiser.step()

    batched_step(), sequential_step()  # warm-up
    batched, sequential = [], []
    for _ in range(rounds):
        for _ in range(5):
            started = time.perf_counter()
            batched_step()
            batched.append(time.perf_counter() - started)
        started = time.perf_counter()
        sequential_step()
        sequential.append(time.perf_counter() - started)
    n = batch.num_sequences
    b, s = statistics.median(batched), statistics.median(sequential)
    return {
        "batch_sequences": n,
        "nodes_per_sequence": batch.num_nodes / n,
        "batched_step_s": b,
        "one_at_a_time_step_s": s,
        "batched_sequences_per_s": n / b,
        "one_at_a_time_sequences_per_s": n / s,
        "ratio": s / b,
        "torch_threads": threads,
    }


def bench_graph_building(profile: str, rounds: int, threads: int) -> dict:
    """JSON load, parse, and graph building of every annotated frame into a cache file."""
    import numpy as np
    import torch

    from sglib.data import road
    from sglib.core.config import profile_config
    from sglib.data.dataset import dataset_root
    from sglib.data.depth import GroundDepth
    from sglib.data.graphs import build_scene_graphs
    from sglib.core.proximity import proximity_from_rid

    path = dataset_root(profile_config(profile).data, Cache.from_environment()) / road.ANNOTATION_FILE
    started = time.perf_counter()
    with open(path) as handle:
        raw = json.load(handle)
    json_s = time.perf_counter() - started
    del raw
    started = time.perf_counter()
    ann = road.load_annotations(path)
    load_s = time.perf_counter() - started
    rows = np.flatnonzero(ann.frames.annotated)
    # proximity as given input (depth is its own cached stage): the flat-ground estimate
    proximity = proximity_from_rid(np.concatenate(GroundDepth().frame_rids(ann, rows)))
    box_proximity = np.zeros(len(ann.boxes.box), dtype=np.int64)
    ptr = ann.frames.box_ptr
    box_proximity[np.concatenate([np.arange(ptr[r], ptr[r + 1]) for r in rows])] = proximity
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            started = time.perf_counter()
            store = build_scene_graphs(ann, rows, box_proximity)
            torch.save({k: getattr(store, k) for k in store.__dataclass_fields__}, Path(tmp) / "graphs.pt")
            times.append(time.perf_counter() - started)
    best = statistics.median(times)
    return {
        "annotated_frames": int(len(rows)),
        "boxes": int(len(ann.boxes.box)),
        "json_load_s": json_s,
        "parse_s": load_s - json_s,
        "graph_build_and_cache_s": best,
        "frames_per_s": len(rows) / best,
    }


def bench_explain(profile: str, rounds: int, threads: int, sequences: int = 200) -> dict:
    """Latency of one sequence's forward pass with its node and temporal attention."""
    import torch

    from sglib.learn.modules import ActionPrediction

    config, ds = _dataset(profile)
    torch.set_num_threads(threads)
    module = ActionPrediction(
        ds.num_features, ds.store.num_relations, len(ds.class_names), asdict(config.model), "pf", 0.02, 1e-5
    ).eval()
    latencies = []
    with torch.inference_mode():
        for _ in range(rounds):
            for i in range(min(sequences, len(ds))):
                started = time.perf_counter()
                batch = ds.collate([i])
                logits, out = module(batch)
                explanation = (out.node_scores.numpy(), out.temporal_weights.numpy(), logits.softmax(1).numpy())
                latencies.append(time.perf_counter() - started)
    assert explanation[1].shape == (1, ds.windows.rows.shape[1])
    return {
        "median_ms": 1e3 * statistics.median(latencies),
        "p95_ms": 1e3 * sorted(latencies)[int(0.95 * len(latencies))],
        "torch_threads": threads,
    }


def bench_study_runner(profile: str, rounds: int, threads: int, runs: int = 12, epochs: int = 20) -> dict:
    """Wall time of one grid of ``runs`` independent downstream trainings (Baseline (No Aug.),
    seeds 0..runs-1, ``epochs`` epochs each, about a study's length) trained serially and on
    the study runner's pool of 2 workers (started in the timing), into fresh results folders;
    their ratio. ``rounds`` is not used: one grid each."""
    from joblib.externals.loky import get_reusable_executor

    from sglib.runs.execution.runner import Job, run_jobs
    from sglib.runs.store.results import ResultsStore

    config, ds = _dataset(profile)
    config = config.override(downstream={"baseline_epochs": epochs}, trainer={"num_threads": threads})
    jobs = [Job("baseline_no_aug", config.override(seed=s), f"bench-{s}") for s in range(runs)]
    seconds = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as folder:
            started = time.perf_counter()
            run_jobs(
                ResultsStore.for_config(
                    config, Cache.from_environment(), Path(folder) / "results", Path(folder) / "figures"
                ),
                jobs,
                workers=workers,
            )
            seconds[workers] = time.perf_counter() - started
    get_reusable_executor().shutdown(wait=True)  # idle workers would keep this process alive
    return {
        "runs": runs,
        "epochs": epochs,
        "serial_s": seconds[1],
        "two_workers_s": seconds[2],
        "speedup": seconds[1] / seconds[2],
        "torch_threads": threads,
    }


def bench_depth(
    profile: str, rounds: int, threads: int, frames: int = 32, batch_size: int = 8, workers: int = 2
) -> dict:
    """``sglib depth``'s engine (:func:`sglib.learn.depth_engine.predict_rids`, one CPU process,
    ``workers`` loader workers) on ``frames`` window frames with boxes of the profile's
    annotations, written as random 1280x960 JPEGs (ROAD's size), through a small randomly
    initialised DPT (hidden 256, 4 layers, 384x384 input; DPT-Large's layout at about 1/60 of
    its parameters), against the model's forward alone on the same preprocessed batches
    (after one warm-up batch); ``rounds`` is not used: one pass each."""
    import shutil

    import cv2
    import numpy as np
    import torch
    from transformers import DPTConfig, DPTForDepthEstimation, DPTImageProcessor

    from sglib.core.config import TrainerConfig, profile_config
    from sglib.data import road
    from sglib.data.dataset import dataset_root
    from sglib.data.depth import DptDepth
    from sglib.data.windows import make_windows
    from sglib.learn.depth_engine import predict_rids

    torch.set_num_threads(threads)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        root = tmp / "road"
        root.mkdir()
        annotations = dataset_root(profile_config(profile).data, Cache.from_environment()) / road.ANNOTATION_FILE
        shutil.copy(annotations, root / road.ANNOTATION_FILE)
        ann = road.load_annotations(root)
        rows = np.unique(make_windows(ann).rows)
        rows = rows[np.diff(ann.frames.box_ptr)[rows] > 0][:frames]
        rng = np.random.default_rng(0)
        for r in rows:
            ann.image_path(r).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(ann.image_path(r)), rng.integers(0, 256, (960, 1280, 3), dtype=np.uint8))
        config = DPTConfig(
            hidden_size=256,
            num_hidden_layers=4,
            num_attention_heads=4,
            intermediate_size=1024,
            image_size=384,
            patch_size=16,
            backbone_out_indices=[0, 1, 2, 3],
            neck_hidden_sizes=[32, 64, 128, 256],
            fusion_hidden_size=64,
        )
        torch.manual_seed(0)
        DPTForDepthEstimation(config).save_pretrained(tmp / "dpt")
        DPTImageProcessor(size={"height": 384, "width": 384}).save_pretrained(tmp / "dpt")
        backend = DptDepth(tmp / "dpt", batch_size=batch_size)
        batches = [
            backend.preprocess(
                [cv2.cvtColor(cv2.imread(str(ann.image_path(r))), cv2.COLOR_BGR2RGB) for r in rows[i : i + batch_size]]
            )
            for i in range(0, len(rows), batch_size)
        ]
        backend.predict(batches[0])  # warm-up
        started = time.perf_counter()
        done = predict_rids(ann, rows, backend, tmp / "rids", TrainerConfig(), workers=workers, progress_every=1e9)
        engine_s = time.perf_counter() - started
        started = time.perf_counter()
        for pixel_values in batches:
            backend.predict(pixel_values)
        forward_s = time.perf_counter() - started
    assert done["frames"] == len(rows)
    return {
        "profile": profile,
        "frames": int(len(rows)),
        "frame_size": "1280x960",
        "batch_size": batch_size,
        "loader_workers": workers,
        "dpt_parameters_m": sum(p.numel() for p in backend.model.parameters()) / 1e6,
        "engine_s": engine_s,
        "forward_only_s": forward_s,
        "engine_frames_per_s": len(rows) / engine_s,
        "forward_only_frames_per_s": len(rows) / forward_s,
        "engine_over_forward": forward_s / engine_s,
        "torch_threads": threads,
    }


BENCHMARKS = {
    "pretraining": bench_pretraining,
    "graph_building": bench_graph_building,
    "explain": bench_explain,
    "study_runner": bench_study_runner,
    "depth": bench_depth,
}


def _child(name: str, profile: str, rounds: int, threads: int, queue) -> None:
    before = _peak_rss_mb()
    result = BENCHMARKS[name](profile, rounds, threads)
    queue.put({**result, "peak_rss_mb": _peak_rss_mb(), "rss_after_imports_mb": before})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", choices=("paper", "smoke"), default="paper")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--only", nargs="+", choices=tuple(BENCHMARKS))
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1, sglib's training default)")
    parser.add_argument(
        "--output", metavar="PATH", help="also write the JSON object to PATH (make bench: benchmarks/results.json)"
    )
    args = parser.parse_args(argv)
    context = multiprocessing.get_context("spawn")
    from importlib import metadata

    from sglib.runs.store.provenance import cpu_kind

    out = {
        "machine": {
            "platform": platform.platform(),
            "cpu": cpu_kind(),
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
        },
        "versions": {
            p: metadata.version(p) for p in ("torch", "torch-geometric", "pytorch-lightning", "numpy", "joblib")
        },
        "profile": args.profile,
        "rounds": args.rounds,
        "threads": args.threads,
    }
    for name in args.only or BENCHMARKS:
        queue = context.Queue()
        child = context.Process(target=_child, args=(name, args.profile, args.rounds, args.threads, queue))
        child.start()
        out[name] = queue.get()
        child.join()
    text = json.dumps(out, indent=2)
    print(text)
    if args.output:
        kept = json.loads(Path(args.output).read_text()) if args.only and Path(args.output).is_file() else {}
        written = {**kept, **{name: out[name] for name in args.only}} if kept else out
        Path(args.output).write_text(json.dumps(written, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
