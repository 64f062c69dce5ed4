# quad-x-pwm-xl.yaml's recipe on the same flights of data/quad-xl, each training window read
# through one of the four symmetries of the quad-X layout drawn at random (training.symmetry:
# the turn of 180 degrees, the mirror through the nose and the one across it; none swaps roll
# and pitch). docs/frames.md, "The quad-X motor-output pair with the layout's symmetries".
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: pwm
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
threads: 2
max_minutes: 40.0
train_only: ["qx-"]
symmetry: all
