# Protocol (b): the shipped model's configuration (hexa-x-rpm.yaml, same CPU budget) on the paper's
# random window split (only to compare with the paper).
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 60
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10
split: random
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 0
max_minutes: 9.0
