# Exploration (session 5, not shipped): the motor-output member of hexa-x-pwm.yaml made blind to
# the CG as hexa-x-rpm-cgfree.yaml (bash training/protocols.sh explore; docs/evaluation.md (a)).
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
rotor_channel: pwm
epochs: 60
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10           # one training window per second of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
train_only: ["wide-"]
threads: 1           # two runs side by side, one core each
max_minutes: 25.0    # 60 epochs take about 20 min on one core beside another run
