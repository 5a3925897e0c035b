in_channels: 42
model:
  conv: mrgin
  dropout: 0.4337997107439693
  embedding_size: 20
  hidden_channels: 64
  num_layers: 1
  pool_ratio: 0.8063183168954862
  pooling: sag
  projection_size: 32
  temporal: lstm_attn
num_relations: 3
pretrain:
  batch_size: 256
  epochs: 50
  lr: 0.00048693516843724703
  node_drop: 0.2
  proximity_shift: 0.2
  tau: 0.5
  weight_decay: 0.0001628504088562489
seed: 0
