"""benchmarks/gpu_depth.py (docs/distributed.md, depth section) runs on the CPU: the script a GPU
machine runs goes through the real engine, on a synthetic ROAD folder, and reports its numbers."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "gpu_depth.py"


def load_script():
    spec = importlib.util.spec_from_file_location("gpu_depth", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def test_gpu_depth_runs_on_the_cpu_and_reports_frames_per_second(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "cache"))
    result = load_script().main(["--device", "cpu", "--frames", "8", "--small", "--batch-size", "4", "--workers", "0"])
    assert json.loads(capsys.readouterr().out) == result
    assert result["frames"] == 8 and result["device"] == "cpu" and result["precision"] == "32"
    assert result["frames_per_s"] > 0 and result["steady_frames_per_s"] > 0  # 2 batches
    assert 0 < result["forward_s"] < result["engine_s"] and 0 < result["share_outside_forward"] < 1
    assert result["gpu_utilisation_percent"]["mean"] is None


def test_a_random_dpt_is_scaled_to_unit_output(tmp_path):
    """A random DPT's output (about 1e-9) would underflow fp16 to a constant map."""
    import torch

    from sglib.data.depth import DptDepth
    from test_depth import save_tiny_dpt

    backend = DptDepth(save_tiny_dpt(tmp_path / "dpt"))
    load_script().unit_output(backend.model, 32)
    with torch.no_grad():
        out = backend.model(pixel_values=torch.randn(1, 3, 32, 32, generator=torch.Generator().manual_seed(0)))
    assert np.isclose(float(out.predicted_depth.max()), 1.0, rtol=1e-4)
