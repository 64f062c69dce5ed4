# One network for every frame (training.model.RotorShared): the same weights judge each rotor from
# its own channels made with the frame's geometry, trained on hexa-X ESC-RPM flights of the
# simulator without its realism effects (data/shared-hexa), exported for other frames with
# `fdi-train export --frame` (docs/frames.md, "One network for every frame").
model: shared
model_extra: {features: [roll, pitch, u, v, w, p, q, r], dropout: 0.1, width: 48, hidden: 64}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 30
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 1
max_minutes: 20.0
