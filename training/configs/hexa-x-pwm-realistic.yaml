# The realistic hexa-X motor-output model (models/experimental/hexa-x-pwm.onnx): the quad-X
# recipe (quad-x-pwm.yaml) on data/hexa-real, the realistic simulator's hexa-X flights (every
# realism effect drawn per vehicle and flight, 100 drawn airframes). Width 64, 30 epochs, at most
# 25 minutes on one core.
model: compact
# roll, pitch, u, v, w, p, q, r and the six rotor channels (relative position and yaw name the
# manoeuvre, not the fault)
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 64, hidden: 128}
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
threads: 1
max_minutes: 25.0
