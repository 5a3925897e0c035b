"""The figure helpers: the paper's case selection (Fig. 1, the wrong Move -> Stop case) on
hand-made saved results, label placement, confusion rows, ablation differences, the encoder
architecture traced from a forward pass, one palette, and print-size fonts."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from sglib.report import figures
from sglib.report.figures import MIN_FONT, MODE_COLOURS
from sglib.report.figures.attention import choose_figure1, choose_wrong_move, label_positions, most_attended_frame

CLASSES = ["AV-Stop", "AV-Mov", "AV-TurRht", "AV-TurLft", "AV-MovRht", "AV-MovLft", "AV-Ovtak"]
AGENTS = ["Ped", "Car", "Cyc", "Mobike", "MedVeh", "LarVeh", "Bus", "EmVeh", "TL", "OthTL"]
CAR, PED, LARVEH, TL = 1, 0, 5, 8


def saved(frames: list[list[list[int]]], y_true, y_pred, confidence, weights):
    """predictions.npz / attention.npz as dicts: ``frames[seq][t]`` lists each frame's agent
    ids (the ego, -1, is added first)."""
    seq_len = len(frames[0])
    agents = [np.array([-1, *frame]) for seq in frames for frame in seq]
    ptr = np.concatenate([[0], np.cumsum([len(a) for a in agents])])
    probs = np.full((len(frames), len(CLASSES)), 0.0, dtype=np.float32)
    for i, (p, c) in enumerate(zip(y_pred, confidence)):
        probs[i] = (1 - c) / (len(CLASSES) - 1)
        probs[i, p] = c
    predictions = {"y_true": np.array(y_true), "y_pred": np.array(y_pred), "probs": probs}
    attention = {
        "node_agent": np.concatenate(agents),
        "node_ptr": ptr,
        "agent_names": np.array(AGENTS),
        "temporal_weights": np.array(weights, dtype=np.float32).reshape(len(frames), seq_len),
    }
    return predictions, attention


def test_figure1_picks_a_correct_move_with_four_agents_in_its_most_attended_frame():
    mov, stop = CLASSES.index("AV-Mov"), CLASSES.index("AV-Stop")
    frames = [
        [[CAR] * 5, [CAR]],  # 0: most confident, but its most attended frame (t=1) has one agent
        [[CAR, PED, PED, CAR], [CAR]],  # 1: four agents at t=0 (most attended), no LarVeh
        [[CAR], [CAR, PED, LARVEH, PED]],  # 2: four agents with a LarVeh at t=1 (most attended)
        [[LARVEH] * 6, [CAR] * 6],  # 3: wrong prediction
    ]
    predictions, attention = saved(
        frames,
        [mov, mov, mov, mov],
        [mov, mov, mov, stop],
        [0.99, 0.95, 0.6, 0.99],
        [[0.2, 0.8], [0.7, 0.3], [0.4, 0.6], [0.5, 0.5]],
    )
    assert most_attended_frame(attention, 1) == 0
    assert choose_figure1(predictions, attention, CLASSES) == (2, 1)
    # without the LarVeh preference the most confident of the eligible ones
    assert choose_figure1(predictions, attention, CLASSES, prefer_agent="EmVeh") == (1, 0)
    with pytest.raises(LookupError):
        choose_figure1(predictions, attention, CLASSES, min_agents=7)
    # with saved hazard lights: a hazard-lit agent in the shown frame wins over a LarVeh
    hazard = np.zeros(len(attention["node_agent"]), dtype=bool)
    hazard[int(attention["node_ptr"][1 * 2 + 0]) + 2] = True  # sequence 1, frame 0: its first pedestrian
    hazard[int(attention["node_ptr"][0 * 2 + 0]) + 1] = True  # sequence 0, frame 0: not its shown frame
    assert choose_figure1(predictions, {**attention, "node_hazard": hazard}, CLASSES) == (1, 0)


def test_wrong_case_is_move_predicted_stop_preferring_a_traffic_light():
    mov, stop, tur = (CLASSES.index(c) for c in ("AV-Mov", "AV-Stop", "AV-TurRht"))
    frames = [[[CAR], [CAR]], [[TL, CAR], [CAR]], [[CAR], [CAR]], [[TL], [TL]]]
    # 0: Mov->Stop confident, no light; 1: Mov->Stop with a light; 2: correct; 3: Mov->TurRht with a light
    predictions, attention = saved(
        frames, [mov, mov, mov, mov], [stop, stop, mov, tur], [0.9, 0.7, 0.99, 0.99], [[0.5, 0.5]] * 4
    )
    assert choose_wrong_move(predictions, attention, CLASSES) == 1
    assert choose_wrong_move(predictions, attention, CLASSES, prefer_agent="Bus") == 0
    # no Mov -> Stop left: any wrong Mov
    predictions["y_pred"] = np.array([tur, tur, mov, tur])
    predictions["probs"][:, tur] = [0.5, 0.6, 0.0, 0.4]
    assert choose_wrong_move(predictions, attention, CLASSES) == 1


def test_label_positions_never_overlap():
    anchors = [(10.0, 50.0), (12.0, 50.0), (14.0, 51.0), (100.0, 50.0)]
    spots = label_positions(anchors, (8.0, 5.0))
    assert spots[0] == anchors[0] and spots[3] == anchors[3]
    for i in range(len(spots)):
        for j in range(i):
            assert abs(spots[i][0] - spots[j][0]) >= 8.0 or abs(spots[i][1] - spots[j][1]) >= 5.0


def test_confusion_rows_show_their_counts():
    from sglib.report.figures.results import row_labels

    assert row_labels(np.array([189, 0]), ("Stop", "Ovtak")) == ["Stop (n=189)", "Ovtak (n=0)"]


class FakeCell:
    def __init__(self, factor, setting, default, values):
        self.labels = {"factor": factor, "setting": setting, "default": default}
        self._values = np.array(values, dtype=float)
        self.runs = tuple(f"run{k}" for k in range(len(values)))  # one run per seed

    def values(self, store):
        return self._values


def test_ablation_differences_are_relative_to_the_default(tmp_path, cache):
    from sglib.report.figures.studies import ablation_differences, ablation_bars
    from sglib.report.tables import ONE_SEED
    from sglib.runs.store.results import ResultsStore

    store = ResultsStore(tmp_path / "results", tmp_path / "figures", cache)

    cells = [
        FakeCell("conv", "mrgin", True, [0.8, 0.9]),
        FakeCell("conv", "rgcn", False, [0.7]),
        FakeCell("pooling", "sag", True, [0.85]),
        FakeCell("pooling", "none", False, [0.9]),
    ]
    diffs = ablation_differences(store, cells)
    assert diffs["conv"]["delta"] == pytest.approx([0.0, -0.15])
    assert diffs["conv"]["spread"] == pytest.approx(np.std([0.8, 0.9], ddof=1))
    assert diffs["pooling"]["spread"] == 0.0 and diffs["pooling"]["err"] == [0.0, 0.0]
    assert ablation_differences(store, cells, spread=0.02)["pooling"]["spread"] == 0.02
    fig = ablation_bars(store, cells)
    assert ONE_SEED not in fig._suptitle.get_text()  # a cell with two seeds
    plt.close(fig)
    fig = ablation_bars(store, cells[2:])
    assert ONE_SEED in fig._suptitle.get_text()  # every cell one seed: the figure says it is not evidence
    plt.close(fig)


def test_encoder_architecture_is_traced_from_a_forward_pass():
    from sglib.models.encoder import SceneGraphEncoder
    from sglib.report.figures.architecture import encoder_architecture, trace_layers
    from test_models import F_IN, make_batch

    batch = make_batch(num_sequences=2, seq_len=3, agents=3)
    encoder = SceneGraphEncoder(F_IN, hidden_channels=64, embedding_size=20, num_layers=2)
    encoder.train()
    layers = trace_layers(encoder, batch)
    assert encoder.training  # mode restored
    assert [layer["name"] for layer in layers] == [
        "input",
        "conv 1",
        "conv 2",
        "pooling",
        "readout",
        "linear",
        "temporal",
        "output",
    ]
    n = batch.num_nodes
    shapes = {layer["name"]: layer["out_shape"] for layer in layers}
    assert shapes["input"] == (n, F_IN) and shapes["conv 1"] == (n, 64)
    assert shapes["pooling"][1] == 64 and shapes["pooling"][0] < n  # SAGPool keeps a share of the nodes
    assert shapes["readout"] == (6, 64) and shapes["linear"] == (6, 64)
    assert shapes["temporal"] == (2, 20) and shapes["output"] == (2, 20)
    fig = encoder_architecture(layers)
    _assert_readable(fig)
    plt.close(fig)


def test_one_palette_for_the_methods():
    from sglib.core.config import MODES
    from sglib.report.figures import explanations, studies

    assert set(MODE_COLOURS) == set(MODES) and len(set(MODE_COLOURS.values())) == len(MODES)
    assert studies.MODE_COLOURS is MODE_COLOURS and explanations.MODE_COLOURS is MODE_COLOURS


def _assert_readable(fig):
    """Every text drawn is at least MIN_FONT pt and the figure fits a double column."""
    fig.canvas.draw()
    assert fig.get_figwidth() <= figures.DOUBLE_COLUMN + 1e-6
    texts = [t for t in fig.findobj(matplotlib.text.Text) if t.get_text().strip()]
    texts += [c.get_text() for ax in fig.axes for table in ax.tables for c in table.get_celld().values()]
    sizes = [t.get_fontsize() for t in texts]
    assert sizes and min(sizes) >= MIN_FONT


def test_class_counts_with_the_rid_table_is_readable():
    from sglib.core.proximity import RID_TABLE
    from sglib.report.figures.data import class_counts

    fig = class_counts({"AV-Stop": 100, "AV-Mov": 1000}, {"AV-Stop": 90, "AV-Mov": 900, "AV-Ovtak": 0})
    table = next(ax for ax in fig.axes if ax.tables).tables[0]
    texts = {cell.get_text().get_text() for cell in table.get_celld().values()}
    assert all(cell in texts for row in RID_TABLE for cell in row)
    _assert_readable(fig)
    plt.close(fig)


@pytest.mark.parametrize("layout", ["tight", "constrained"])
@pytest.mark.parametrize("title", [None, "Spatial fidelity"])
def test_the_depth_note_overlaps_no_subplot_title(tmp_path, layout, title):
    """The note comes after the figure's layout; the title it is added to keeps clear of every subplot and its title."""
    note = "depth: flat-ground estimate, not DPT"
    constrained = layout if layout == "constrained" else None
    fig, axes = plt.subplots(1, 2, figsize=(figures.SINGLE_COLUMN, 2.0), layout=constrained)
    try:
        for ax in axes:
            ax.set_title("AV-Mov recall\nby proximity class")
        if title:
            fig.suptitle(title)
        if layout == "tight":
            fig.tight_layout()
        figures.save_as(fig, tmp_path / "f.png", note)
        assert fig._suptitle.get_text() == (f"{title}\n{note}" if title else note)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        box = fig._suptitle.get_window_extent(renderer)
        for ax in axes:
            assert not box.overlaps(ax.title.get_window_extent(renderer))
            assert not box.overlaps(ax.get_window_extent(renderer))
    finally:
        plt.close(fig)
