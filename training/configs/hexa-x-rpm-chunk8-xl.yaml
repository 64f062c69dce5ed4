# The chunked member (hexa-x-rpm-chunk8-b512.yaml) on data/main-xl (session 7): data/main-wide plus
# 480 training-only flights (prefix "xl-": 450 with one rotor damaged 1-20 % from a random onset,
# 30 healthy), which take no part in the split's draw, so the validation and test flights stay
# those of data/main-wide. About 1.9x the training windows; the chunks' 4.5x speed pays for them
# within the CPU budget of one window-by-window member (25 minutes on one core; the cosine
# schedule ends with the budget).
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, valid: true, dropout: 0.1, width: 96, hidden: 192}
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
train_only: ["wide-", "xl-"]
threads: 1
max_minutes: 25.0
