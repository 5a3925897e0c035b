"""The graph encoder architecture (paper, Fig. "Graph Encoder architecture") drawn from the
model itself: the layers of a :class:`~sglib.models.encoder.SceneGraphEncoder` and the tensor
shapes a forward pass gives them, recorded with forward hooks (notebook 03)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import torch

from sglib.report.figures import MIN_FONT, SINGLE_COLUMN


def _shape(value) -> tuple[int, ...]:
    """Shape of a module's output: a tensor, or the main tensor of a NamedTuple output
    (``x`` of SAGPool, ``context`` of the temporal module), else its first tensor."""
    if isinstance(value, torch.Tensor):
        return tuple(value.shape)
    if hasattr(value, "_fields"):
        for field in ("x", "context"):
            if field in value._fields:
                return tuple(getattr(value, field).shape)
    tensors = [v for v in (value if isinstance(value, (tuple, list)) else ()) if isinstance(v, torch.Tensor)]
    return tuple(tensors[0].shape) if tensors else ()


def trace_layers(encoder, batch) -> list[dict]:
    """One forward of ``encoder`` on ``batch`` (no grad, eval mode restored after), returning
    its stages in order: ``name``, ``module`` (class name), ``detail`` (repr's first line),
    ``in_shape`` and ``out_shape``. The add readout (a scatter, not a module) is listed
    between pooling and the linear layer, with the shapes around it."""
    records: list[dict] = []
    named = [(f"conv {i + 1}", conv) for i, conv in enumerate(encoder.convs)]
    named += [("pooling", encoder.pool), ("linear", encoder.readout), ("temporal", encoder.temporal)]
    handles = []
    for name, module in named:

        def hook(mod, args, output, name=name):
            records.append(
                {
                    "name": name,
                    "module": type(mod).__name__,
                    "detail": repr(mod).splitlines()[0],
                    "in_shape": _shape(args[0]) if args else (),
                    "out_shape": _shape(output),
                }
            )

        handles.append(module.register_forward_hook(hook))
    was_training = encoder.training
    encoder.eval()
    try:
        with torch.no_grad():
            out = encoder(batch)
    finally:
        for handle in handles:
            handle.remove()
        encoder.train(was_training)
    at = next(i for i, r in enumerate(records) if r["name"] == "linear")
    records.insert(
        at,
        {
            "name": "readout",
            "module": "add",
            "detail": "sum over each graph's kept nodes",
            "in_shape": records[at - 1]["out_shape"],
            "out_shape": records[at]["in_shape"],
        },
    )
    records.insert(
        0,
        {
            "name": "input",
            "module": "SequenceBatch",
            "detail": f"{batch.num_sequences} x {batch.seq_len} scene graphs",
            "in_shape": (),
            "out_shape": tuple(batch.x.shape),
        },
    )
    records.append(
        {
            "name": "output",
            "module": "context g",
            "detail": "spatio-temporal embedding",
            "in_shape": records[-1]["out_shape"],
            "out_shape": tuple(out.context.shape),
        }
    )
    return records


_COLOURS = {
    "input": "#deebf7",
    "conv": "#c6dbef",
    "pooling": "#fdd0a2",
    "readout": "#e5f5e0",
    "linear": "#c7e9c0",
    "temporal": "#dadaeb",
    "output": "#f0f0f0",
}


def _fmt(shape: tuple[int, ...]) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ")"


def encoder_architecture(layers: list[dict], title: str = "Graph encoder $f_\\theta$"):
    """Vertical block diagram of :func:`trace_layers`' stages, top to bottom, each block
    with its module, and the tensor shape on each arrow (N nodes, K kept, B x T graphs)."""
    n = len(layers)
    step = 0.62
    fig, ax = plt.subplots(figsize=(SINGLE_COLUMN * 0.72, step * n + 0.35))
    ax.set_xlim(0, 1)
    ax.set_ylim(-step * (n - 0.6), 0.3)
    ax.set_axis_off()
    for k, layer in enumerate(layers):
        y = -k * step
        kind = layer["name"].split()[0]
        ax.text(
            0.5,
            y,
            f"{layer['name']}: {layer['module']}",
            ha="center",
            va="center",
            fontsize=MIN_FONT + 0.5,
            bbox={"boxstyle": "round,pad=0.35", "facecolor": _COLOURS.get(kind, "white"), "ec": "0.3", "lw": 0.6},
        )
        if k < n - 1:
            ax.annotate(
                "",
                xy=(0.5, y - step + 0.17),
                xytext=(0.5, y - 0.17),
                arrowprops={"arrowstyle": "-|>", "lw": 0.7, "color": "0.25"},
            )
            ax.text(
                0.54, y - step / 2, _fmt(layer["out_shape"]), ha="left", va="center", fontsize=MIN_FONT, color="0.2"
            )
    ax.set_title(title, fontsize=MIN_FONT + 1)
    return fig
