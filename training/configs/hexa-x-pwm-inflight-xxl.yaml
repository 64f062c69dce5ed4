# A member of the motor-output model for after the in-flight baseline on data/main-xxl (session 10):
# hexa-x-pwm-inflight-xl.yaml with 960 more training-only flights of data/main's kind (prefix
# "xxl-"), 1,994 training flights against 1,034 and 554; the validation and test flights are
# data/main-wide's.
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
train_only: ["wide-", "xl-", "xxl-"]
threads: 1
max_minutes: 40.0
