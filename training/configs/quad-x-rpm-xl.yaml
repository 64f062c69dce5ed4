# quad-x-rpm.yaml's recipe on data/quad-xl (data/quad and 1080 training-only flights of 150 more
# airframes, prefix qx-; the validation and test flights are data/quad's). models/quad-x-rpm.onnx
# is the same with the layout's symmetries (quad-x-rpm-xl-sym.yaml), chosen over this one on the
# validation flights (docs/frames.md, "quad-X with ESC RPM").
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4], dropout: 0.1, width: 64, hidden: 128}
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
train_only: ["qx-"]
