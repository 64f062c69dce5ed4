# Protocol (f): compact trained on several airframes, each mapped onto share 1 with its own
# healthy baseline; scored on unseen airframes without and with their calibration.
model: compact
epochs: 40
batch: 64
lr: 0.002
stride: 5
split: airframe
val_frac: 0.2
test_frac: 0.0
calibrate_airframes: true
threads: 0
max_minutes: 6.0
