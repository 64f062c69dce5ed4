# The hexa-X ESC-RPM model for several damaged rotors (docs/multi-fault.md) on yet more flights:
# data/multi-train-xxl, data/multi-train-xl's 910 flights and 840 more of the same simulator
# (without its realism effects) with two (400) or three (400) damaged rotors and 40 healthy.
# A wider network (96 channels, head 192) than hexa-x-rpm-multi-xxl, 45 epochs. At most 80 minutes on two cores.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 45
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
max_minutes: 80.0
