# The shipped hexa-X motor-output model (models/hexa-x-pwm.onnx), for vehicles without ESC telemetry.
model: compact
rotor_channel: pwm
epochs: 60
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 5
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 0
max_minutes: 8.0
