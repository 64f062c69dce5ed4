# The several-rotor RPM recipe (hexa-x-rpm-multi-xxl.yaml) blind to the CG, as hexa-x-rpm is: the
# rotor channels projected off the mixer's roll and pitch patterns (docs/realism.md, "ESC RPM with
# the in-flight baseline": whether the airflow wander then leaves the gate shut). Not shipped.
model: compact
model_extra: {features: [roll, pitch, u, v, w, p, q, r], cg_free: true, dropout: 0.1, width: 64, hidden: 128}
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
