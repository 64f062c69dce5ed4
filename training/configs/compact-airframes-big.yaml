# Protocol (f), with data: the 8 training airframes of data/af-train plus the reference airframe's
# flights of data/main-wide (data/af-train-big), every airframe mapped onto share 1 by its own
# healthy baseline; the network of the shipped models. Validation by flight (the unseen airframes
# of data/af-test are the test); 40 epochs on one core.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
epochs: 40
batch: 64
lr: 0.002
stride: 10
split: flight
val_frac: 0.15
test_frac: 0.0
calibrate_airframes: true
threads: 1
max_minutes: 30.0
