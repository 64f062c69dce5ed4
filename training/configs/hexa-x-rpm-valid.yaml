# The unpadded (valid) network of the chunk configs trained window by window (chunk 0, batch 64,
# as hexa-x-rpm-cgfree.yaml) on the same stride-8 windows: session 6, to tell what the unpadded
# convolutions cost from what training in chunks costs.
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, valid: true, dropout: 0.1, width: 96, hidden: 192}
chunk: 0
weight_decay: 0.0001
rotor_channel: rpm
epochs: 60
batch: 64
lr: 0.002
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
