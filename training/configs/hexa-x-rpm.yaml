# A member of the shipped hexa-X ESC-RPM model (models/hexa-x-rpm.onnx, the daemon's default):
# three runs of this config (init seeds 1, 2 and 4; the same split) averaged in one graph by
# `fdi-train ensemble` (bash training/protocols.sh models).
model: compact
# Direct inputs: roll, pitch, u, v, w, p, q, r and the rotor channels (plus the rotor deviations and
# log shares the network derives); relative position and yaw identify the manoeuvre, not the fault.
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1}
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
threads: 0
max_minutes: 15.0     # 60 epochs take 4-7 min on 2 cores when quiet (9.0 cut a-compact at 45)
