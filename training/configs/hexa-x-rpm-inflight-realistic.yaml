# The realistic hexa-X ESC-RPM model for after the in-flight baseline: hexa-x-rpm-realistic.yaml
# with every training and validation flight mapped onto equal rotor shares by its own in-flight
# baseline, learnt from its first 10 s of steady flight as the daemon learns it (as
# hexa-x-pwm-inflight-realistic.yaml for the motor outputs). Measured, not shipped:
# docs/frames.md, "hexa-X on realistic held-out flights".
model: compact
# roll, pitch, u, v, w, p, q, r and the six rotor channels (relative position and yaw name the
# manoeuvre, not the fault)
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 64, hidden: 128}
weight_decay: 0.0001
rotor_channel: rpm
calibrate_flights: true
baseline_steady_states: 100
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
