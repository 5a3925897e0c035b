in_channels: 42
model:
  conv: mrgin
  dropout: 0.009300655826640969
  embedding_size: 20
  hidden_channels: 64
  num_layers: 2
  pool_ratio: 0.5579993298829511
  pooling: sag
  projection_size: 32
  temporal: lstm_attn
num_relations: 3
pretrain:
  batch_size: 256
  epochs: 50
  lr: 0.009787419488926004
  node_drop: 0.2
  proximity_shift: 0.2
  tau: 0.5
  weight_decay: 1.5942480404448982e-06
seed: 0
