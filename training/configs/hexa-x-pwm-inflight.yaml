# models/hexa-x-pwm-inflight.onnx (three runs, init seeds 1, 2, 3; the two whose average has the
# lowest validation MSE kept and averaged: training/protocols.sh pwm-inflight): the motor-output
# model for after the in-flight baseline, trained on flights each mapped onto equal rotor shares
# by its own in-flight baseline (calibrate_flights), on data/main-xl: data/main-wide plus 480
# training-only flights (prefix "xl-"); the validation and test flights are data/main-wide's.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
rotor_channel: pwm
calibrate_flights: true
epochs: 60
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
train_only: ["wide-", "xl-"]
threads: 1
max_minutes: 30.0
