# The hexa-X motor-output model for several damaged rotors (docs/multi-fault.md) on the flights of
# the shipped RPM one: data/multi-train-xxl, 1,750 flights of the simulator without its realism
# effects with one (150), two (740) or three (780) damaged rotors and 80 healthy, read from their
# motor outputs. The network and epochs of hexa-x-rpm-multi-xxl. At most 45 minutes on two cores.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: pwm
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
