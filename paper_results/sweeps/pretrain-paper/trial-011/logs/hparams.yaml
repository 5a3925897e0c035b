in_channels: 42
model:
  conv: mrgin
  dropout: 0.018864641927912883
  embedding_size: 20
  hidden_channels: 64
  num_layers: 1
  pool_ratio: 0.43659529867404584
  pooling: sag
  projection_size: 32
  temporal: lstm_attn
num_relations: 3
pretrain:
  batch_size: 256
  epochs: 50
  lr: 0.0004980713485522408
  node_drop: 0.2
  proximity_shift: 0.2
  tau: 0.5
  weight_decay: 1.14113923048059e-06
seed: 0
