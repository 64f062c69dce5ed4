# Protocol (f): compact trained on several airframes, each mapped onto share 1 with its own
# healthy baseline; scored on unseen airframes without and with their calibration.
# The network of the shipped models (width 96, head 192), 120 epochs.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 96, hidden: 192}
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
