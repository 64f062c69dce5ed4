# The realistic hexa-X ESC-RPM recipe (hexa-x-rpm-realistic.yaml) on data/hexa-real-xl:
# data/hexa-real and 1080 training-only flights of 150 more drawn airframes (prefix hx-; the
# validation and test flights are data/hexa-real's), as quad-x-rpm-xl.yaml is for quad-X
# (docs/frames.md, "hexa-X on realistic held-out flights").
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 64, hidden: 128}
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
threads: 2
max_minutes: 40.0
train_only: ["hx-"]
