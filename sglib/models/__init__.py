"""Encoder f_theta, projection head p_phi and downstream decoder q_psi."""

from sglib.models.encoder import EncoderOutput, SceneGraphEncoder, split_sequences
from sglib.models.heads import ActionDecoder, ProjectionHead
from sglib.models.mrgin import CONVS, RGAT, RGCN, MultiRelationalGINConv, make_conv
from sglib.models.sagpool import POOLINGS, NoPool, PoolOutput, SAGPool, make_pool, topk_per_graph
from sglib.models.temporal import (
    TEMPORALS,
    LSTMAttention,
    LSTMLast,
    LSTMMean,
    TemporalOutput,
    make_temporal,
)

__all__ = [
    "CONVS",
    "POOLINGS",
    "TEMPORALS",
    "ActionDecoder",
    "EncoderOutput",
    "LSTMAttention",
    "LSTMLast",
    "LSTMMean",
    "MultiRelationalGINConv",
    "NoPool",
    "PoolOutput",
    "ProjectionHead",
    "RGAT",
    "RGCN",
    "SAGPool",
    "SceneGraphEncoder",
    "TemporalOutput",
    "make_conv",
    "make_pool",
    "make_temporal",
    "split_sequences",
    "topk_per_graph",
]
