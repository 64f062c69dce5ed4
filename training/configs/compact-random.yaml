# Protocol (b): the shipped members' network (hexa-x-rpm.yaml: width 96, 60 epochs, the same CPU
# budget) on the paper's random window split of data/main (only to compare with the paper).
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1, width: 96, hidden: 192}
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
threads: 1           # beside another run, one core each
max_minutes: 25.0    # as hexa-x-rpm.yaml (60 epochs)
