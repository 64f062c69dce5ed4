# A second member for the several-rotor RPM model: hexa-x-rpm-multi-xxl (data/multi-train-xxl,
# the same split and recipe) with another initialisation; fdi-train ensemble averages the two
# (runs/hexa-x-rpm-multi-xxl-ens2, scored, not shipped: docs/multi-fault.md).
# At most 45 minutes on two cores.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 60
init_seed: 2          # hexa-x-rpm-multi-xxl is the first member
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 5            # two training windows per second of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 2
max_minutes: 45.0
