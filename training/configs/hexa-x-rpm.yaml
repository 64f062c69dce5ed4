# A member of the session-2 hexa-X ESC-RPM model (shipped in sessions 2-4; models/hexa-x-rpm.onnx is now hexa-x-rpm-cgfree.yaml):
# runs of this config and of hexa-x-rpm-w64.yaml (the same split and normalisation) averaged in
# one graph by `fdi-train ensemble` (bash training/protocols.sh models).
model: compact
# Direct inputs: roll, pitch, u, v, w, p, q, r and the rotor channels (plus the rotor deviations and
# log shares the network derives); relative position and yaw identify the manoeuvre, not the fault.
# Width 96 / head 192: on the validation flights a single network scored 88.4 % all rotors within
# 1 point at width 48, 93.9 % at 64 and 95.9 % at 96 (60 epochs each, docs/evaluation.md (a)).
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
rotor_channel: rpm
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
# data/main-wide = data/main + 210 flights with severities up to 28 % that only train: the tested
# range (0-20 %) then ends inside the training distribution (the top bin was underestimated).
# The split of data/main's own flights, and so its test flights, stay as without them.
train_only: ["wide-"]
threads: 1           # two runs side by side, one core each
max_minutes: 25.0    # 60 epochs take about 20 min on one core beside another run
