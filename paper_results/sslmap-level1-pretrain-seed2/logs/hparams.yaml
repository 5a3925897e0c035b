in_channels: 42
model:
  conv: mrgin
  dropout: 0.0
  embedding_size: 20
  hidden_channels: 64
  num_layers: 2
  pool_ratio: 0.5
  pooling: sag
  projection_size: 32
  temporal: lstm_attn
num_relations: 3
pretrain:
  batch_size: 256
  epochs: 50
  lr: 0.001
  node_drop: 0.2
  proximity_shift: 0.2
  tau: 0.5
  weight_decay: 1.0e-05
seed: 2
