# models/hexa-x-pwm.onnx (two runs, init seeds 1 and 2, averaged): hexa-X without ESC telemetry,
# judged from the motor outputs (RCOU / SERVO_OUTPUT_RAW) until the flight's in-flight baseline
# is learnt.
model: compact
# Direct inputs: attitude, body velocities and rates and the rotor channels (plus the rotor
# deviations and log shares the network derives); relative position and yaw describe the
# manoeuvre, not the fault.
model_extra: {features: [roll, pitch, u, v, w, p, q, r, rotor1, rotor2, rotor3, rotor4, rotor5, rotor6], dropout: 0.1, width: 96, hidden: 192}
weight_decay: 0.0001
rotor_channel: pwm
epochs: 60
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 10           # one training window per second of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
train_only: ["wide-"]  # as hexa-x-rpm.yaml
threads: 1           # two runs side by side, one core each
max_minutes: 25.0    # 60 epochs take about 20 min on one core beside another run
