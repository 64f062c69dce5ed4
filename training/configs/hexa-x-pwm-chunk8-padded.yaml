# The shipped motor-output members' network (hexa-x-pwm.yaml: padded, plain inputs, the rotor
# channels read as they are) trained in chunks as the shipped RPM members since session 7
# (hexa-x-rpm-chunk8-padded.yaml): chunks of 8 windows 0.8 s apart, 512 windows a step, learning
# rate 0.004, 200 epochs or the 25-minute budget of one window-by-window member (session 8).
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1, width: 96, hidden: 192}
chunk: 8
weight_decay: 0.0001
rotor_channel: pwm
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
train_only: ["wide-"]
threads: 1
max_minutes: 25.0
