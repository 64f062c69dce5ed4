# hexa-plus-rpm.yaml's recipe on data/hexa-plus-xl (data/hexa-plus and 1080 training-only flights of
# 150 more airframes, prefix hpx-; the validation and test flights are data/hexa-plus's): do
# four times the flights help the hexa-plus RPM network as they help quad-X's? (docs/frames.md)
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
train_only: ["hpx-"]
