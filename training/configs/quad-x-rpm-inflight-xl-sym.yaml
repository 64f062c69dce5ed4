# The quad-X ESC-RPM model for after the in-flight baseline: quad-x-rpm-xl-sym.yaml (the shipped
# quad-x-rpm's recipe) with every training and validation flight mapped onto equal rotor shares by
# its own in-flight baseline, learnt from its first 10 s of steady flight as the daemon learns it.
# Measured, not shipped: docs/frames.md, "quad-X with ESC RPM".
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: rpm
calibrate_flights: true
baseline_steady_states: 100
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
symmetry: all
