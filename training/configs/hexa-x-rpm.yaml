# The shipped hexa-X ESC-RPM model (models/hexa-x-rpm.onnx), the daemon's default.
model: compact
rotor_channel: rpm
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
