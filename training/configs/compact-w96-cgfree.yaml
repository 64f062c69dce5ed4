# compact-w96.yaml blind to the CG (cg_free, as the shipped RPM members since session 5), for protocol (e).
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
epochs: 40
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
max_minutes: 10.0     # protocols (c)-(e) with the shipped width (session 2)
