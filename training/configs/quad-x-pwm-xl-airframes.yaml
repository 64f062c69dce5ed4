# quad-x-pwm-xl.yaml's recipe on the same flights of data/quad-xl, each airframe mapped onto share 1
# by its own healthy baseline before training (calibrate_airframes): a model for vehicles with an
# airframe calibration, which can read a damage there from take-off (docs/frames.md, "A baseline a
# real vehicle keeps"; measured, not shipped).
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: pwm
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
calibrate_airframes: true
