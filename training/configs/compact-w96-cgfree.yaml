# compact-w96.yaml blind to the CG (cg_free, as the shipped RPM model), for protocol (e).
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r], cg_free: true, dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
epochs: 40
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10           # one training window per second of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 0           # all cores
max_minutes: 10.0    # the CPU budget of a protocol run
