in_channels: 42
model:
  conv: mrgin
  dropout: 0.49747432012430687
  embedding_size: 20
  hidden_channels: 64
  num_layers: 1
  pool_ratio: 0.8320388370057878
  pooling: sag
  projection_size: 32
  temporal: lstm_attn
num_relations: 3
pretrain:
  batch_size: 256
  epochs: 50
  lr: 0.004119133258993279
  node_drop: 0.2
  proximity_shift: 0.2
  tau: 0.5
  weight_decay: 3.177895085715496e-05
seed: 0
