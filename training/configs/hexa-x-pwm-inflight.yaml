# A member of the motor-output model for after the daemon's in-flight baseline is learnt
# (monitor.model.baseline; docs/evaluation.md (a), session 9): hexa-x-pwm.yaml with every training and
# validation flight mapped onto equal rotor shares by its own in-flight baseline, learnt from its
# first steady states as the daemon learns it, and the flights without one left out.
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1, width: 96, hidden: 192}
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
train_only: ["wide-"]
threads: 1
max_minutes: 25.0
