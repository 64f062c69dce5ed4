# hexa-x-rpm-multi-xxl's network, recipe and flights, each training window read as it is or
# through the mirror through the nose (training.symmetry), drawn at random. At most 45 minutes
# on two cores.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 60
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
symmetry: mirror
