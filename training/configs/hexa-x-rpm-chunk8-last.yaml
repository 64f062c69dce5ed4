# hexa-x-rpm-chunk8.yaml with the last convolution output (the window's last 21 states) in the
# head beside the pooled ones (last: true): session 6, no better on the validation flights.
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, valid: true, last: true, dropout: 0.1, width: 96, hidden: 192}
chunk: 8
weight_decay: 0.0001
rotor_channel: rpm
epochs: 60
batch: 128
lr: 0.003
nll_weight: 0.1
output_scale: 0.1
stride: 8
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
train_only: ["wide-"]
threads: 1
max_minutes: 25.0
