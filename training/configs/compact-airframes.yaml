# Protocol (f): compact trained on several airframes, each mapped onto share 1 with its own
# healthy baseline; scored on unseen airframes without and with their calibration.
# The network of the shipped models (width 96, head 192), 120 epochs.
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
epochs: 120
batch: 64
lr: 0.002
stride: 10
split: airframe
val_frac: 0.2
test_frac: 0.0
calibrate_airframes: true
threads: 1
max_minutes: 25.0
