# A hexa-X motor-output model for several damaged rotors at once (docs/multi-fault.md): one width-64
# `compact` on data/multi-train, flights of the simulator without its realism effects (the
# shipped hexa-X models' world) with one, two or three rotors losing 1-20 % of their blade tips,
# from a random onset or from the start, and healthy flights. At most 25 minutes on one core.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: pwm
epochs: 40
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 5            # two training windows per second of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 1
max_minutes: 25.0
