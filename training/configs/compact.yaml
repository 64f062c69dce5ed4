# The compact temporal CNN (training.model.CompactCNN): the default network.
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1}
weight_decay: 0.0001
epochs: 30
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10           # one training window per second of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 0           # all cores
max_minutes: 4.0     # the CPU budget of a protocol run
