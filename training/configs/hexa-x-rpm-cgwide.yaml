# Exploration (session 4, not shipped): a member of the shipped RPM model (hexa-x-rpm.yaml) trained
# with 300 more training-only flights whose per-flight CG shift is 2.5x wider (fdi-sitl generate
# --cg-spread-mm 5: sd 5 mm, at most 10 mm), to see whether the network learns to tell a CG shift
# from damage (docs/evaluation.md (a)). bash training/protocols.sh explore.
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
train_only: ["wide-", "cgwide-"]
threads: 2           # alone on the machine
max_minutes: 32.0
