in_channels: 42
model:
  conv: mrgin
  dropout: 0.002840418193851211
  embedding_size: 20
  hidden_channels: 64
  num_layers: 1
  pool_ratio: 0.5167228586694248
  pooling: sag
  projection_size: 32
  temporal: lstm_attn
num_relations: 3
pretrain:
  batch_size: 256
  epochs: 50
  lr: 0.00032786144197184333
  node_drop: 0.2
  proximity_shift: 0.2
  tau: 0.5
  weight_decay: 0.0003564633440082414
seed: 0
