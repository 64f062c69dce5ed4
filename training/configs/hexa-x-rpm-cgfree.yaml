# A member of the shipped hexa-X ESC-RPM model (models/hexa-x-rpm.onnx, the daemon's default,
# session 5): two runs of this config (init seeds 1 and 2, the same split and normalisation)
# averaged in one graph by `fdi-train ensemble` (bash training/protocols.sh models).
model: compact
# Blind to the CG (cg_free): a CG shift moves the rotors by the pattern of the mixer's roll and
# pitch factors, as damage does in part, and each flight draws its own CG shift; the network
# reads the rotor deviations and log shares with that pattern projected out, plus the rotor mean
# (the throttle), and not the raw rotor channels (training.model.CompactCNN). On the validation
# flights the damaged rotor's per-flight error then no longer follows the CG shift (correlation
# 0.63 -> 0.09) and the pair scores 99.07 % all rotors within 1 point, published, against 98.63 %
# for the session-2 pair (hexa-x-rpm.yaml + hexa-x-rpm-w64.yaml; docs/evaluation.md (a)).
# Direct inputs: roll, pitch, u, v, w, p, q, r. Width 96 / head 192 as hexa-x-rpm.yaml.
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, dropout: 0.1, width: 96, hidden: 192}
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
