# hexa-x-rpm-realistic.yaml's recipe on the same flights of data/hexa-real, each training window read
# as it is or through the mirror through the nose (training.symmetry): the mirror keeps the roll
# and pitch axes, whose tune and vibration modes the realistic simulator draws apart (the turns
# of 120 degrees would mix them).
model: compact
# roll, pitch, u, v, w, p, q, r and the six rotor channels (relative position and yaw name the
# manoeuvre, not the fault)
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: rpm
epochs: 30
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10           # one training window per second of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 1
max_minutes: 25.0
symmetry: mirror
