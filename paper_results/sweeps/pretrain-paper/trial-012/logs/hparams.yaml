in_channels: 42
model:
  conv: mrgin
  dropout: 0.02670070179887436
  embedding_size: 20
  hidden_channels: 64
  num_layers: 1
  pool_ratio: 0.4712641305233728
  pooling: sag
  projection_size: 32
  temporal: lstm_attn
num_relations: 3
pretrain:
  batch_size: 256
  epochs: 50
  lr: 0.0014112551115484937
  node_drop: 0.2
  proximity_shift: 0.2
  tau: 0.5
  weight_decay: 1.2523026899869437e-06
seed: 0
