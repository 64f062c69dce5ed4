# models/hexa-x-rpm.onnx (two runs, init seeds 1 and 2, averaged: fdi-train ensemble): hexa-X
# with ESC RPM. Blind to the CG (cg_free: the rotor channels projected off the mixer's roll and
# pitch patterns, plus the rotor mean); trained in chunks of 8 windows 0.8 s apart (each
# convolution run once over the chunk, the few outputs that read a window's padding computed for
# each window: the same function as window by window), 64 chunks a step.
model: compact
# Direct inputs: attitude, body velocities and rates. Relative position and yaw describe the
# manoeuvre, not the fault; the raw rotor channels carry the CG pattern, so only the channels the
# network derives from them (deviations, log shares, their mean) are read.
model_extra: {features: [roll, pitch, u, v, w, p, q, r], cg_free: true, dropout: 0.1, width: 96, hidden: 192}
chunk: 8
weight_decay: 0.0001
rotor_channel: rpm
epochs: 200
batch: 512
lr: 0.004
nll_weight: 0.1
output_scale: 0.1
stride: 8
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
# data/main-wide = data/main + 210 flights with severities up to 28 % that only train: the tested
# range (0-20 %) then ends inside the training distribution. The split of data/main's own
# flights, and so its test flights, stay as without them.
train_only: ["wide-"]
threads: 1           # two runs side by side, one core each
max_minutes: 25.0
