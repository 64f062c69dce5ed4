# An experiment of session 7 (docs/evaluation.md, Speed): the shipped RPM members' network
# (hexa-x-rpm-cgfree.yaml, padded, window by window) pooling only its interior outputs, those
# whose receptive field holds none of the padding (positions 2-11 of 13: states 6-98), the
# outputs that windows 8 states apart share. Does the padded network owe its half point over
# the unpadded one (valid) to its outputs at the window's edges?
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, interior: true, dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 60
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10           # one training window per second of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
train_only: ["wide-"]
threads: 1           # two runs side by side, one core each
max_minutes: 25.0    # 60 epochs take about 20 min on one core beside another run
