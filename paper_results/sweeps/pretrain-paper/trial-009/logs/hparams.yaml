in_channels: 42
model:
  conv: mrgin
  dropout: 0.011438713279981694
  embedding_size: 20
  hidden_channels: 64
  num_layers: 1
  pool_ratio: 0.3251880759097658
  pooling: sag
  projection_size: 32
  temporal: lstm_attn
num_relations: 3
pretrain:
  batch_size: 256
  epochs: 50
  lr: 0.0009379269168694655
  node_drop: 0.2
  proximity_shift: 0.2
  tau: 0.5
  weight_decay: 3.5859426665017597e-06
seed: 0
