# The motor-output members (hexa-x-pwm.yaml: plain inputs, the rotor channels read as they are)
# as the chunked RPM member on data/main-xl (hexa-x-rpm-chunk8-xl.yaml, session 7): unpadded
# network, chunks of 8 windows, 512 windows a step, the CPU budget of one window-by-window member.
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], valid: true, dropout: 0.1, width: 96, hidden: 192}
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
train_only: ["wide-", "xl-"]
threads: 1
max_minutes: 25.0
