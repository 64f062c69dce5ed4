# hexa-x-rpm-realistic.yaml with the rotor channels projected off the collective and the mixer's
# roll and pitch patterns (cg_free), and a channel of the rotor mean. Measured, not shipped:
# docs/frames.md, "hexa-X on realistic held-out flights".
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r], cg_free: true, dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: rpm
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
threads: 1
max_minutes: 25.0
