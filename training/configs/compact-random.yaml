# Protocol (b): the shipped members' width (96, head 192), 60 epochs, on the paper's random
# window split of data/main (only to compare with the paper).
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 60
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10
split: random
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 1           # beside another run, one core each
max_minutes: 25.0    # as a shipped member
