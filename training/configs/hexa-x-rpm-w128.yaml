# A candidate member of the shipped hexa-X ESC-RPM model: hexa-x-rpm.yaml at width 128 / head 256
# (session 3: training and validation flights were fitted equally well at width 96, 96.0-96.3 %
# against 95.4-95.9 % all rotors, and 120 epochs did no better than 60: capacity, not data).
model: compact
# Direct inputs: roll, pitch, u, v, w, p, q, r and the rotor channels (plus the rotor deviations and
# log shares the network derives); relative position and yaw identify the manoeuvre, not the fault.
# Single networks on the validation flights, all rotors within 1 point: width 48 88.4 %, 64 93.9 %,
# 96 95.9 % (60 epochs each, docs/evaluation.md (a)).
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17], dropout: 0.1, width: 128, hidden: 256}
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
max_minutes: 40.0    # 60 epochs of width 128 take about 33 min on one core beside another run
