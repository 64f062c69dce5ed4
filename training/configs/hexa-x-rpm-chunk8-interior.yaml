# The interior network (hexa-x-rpm-interior.yaml: padded, pooling only the outputs that reach no
# padding) trained in chunks as the chunked member (hexa-x-rpm-chunk8-b512.yaml): chunks of 8
# windows 0.8 s apart, 64 a step (512 windows), learning rate 0.004, 200 epochs (session 7).
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, interior: true, dropout: 0.1, width: 96, hidden: 192}
chunk: 8
weight_decay: 0.0001
rotor_channel: rpm
epochs: 200
batch: 512
lr: 0.004
nll_weight: 0.1
output_scale: 0.1
stride: 8
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
train_only: ["wide-"]
threads: 1
max_minutes: 25.0
