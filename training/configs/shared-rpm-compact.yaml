# The per-frame comparison for shared-rpm.yaml: a compact network of the same width on the same
# hexa-X flights (docs/frames.md, "One network for every frame").
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r], dropout: 0.1, width: 48, hidden: 64}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 30
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 1
max_minutes: 20.0
