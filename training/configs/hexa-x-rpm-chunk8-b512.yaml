# The shipped RPM members' network (hexa-x-rpm-cgfree.yaml: blind to the CG, width 96, head 192)
# trained in chunks (session 6): unpadded convolutions (valid) that skip each window's first
# 7 states, and 8 consecutive windows of a flight, 0.8 s apart (stride 8, the network's own),
# computed in one pass per chunk; a step is 64 chunks (as many places in the data as the 64
# windows of a step drawn one by one), 512 windows, learning rate 0.004; 200 epochs take about
# 14 minutes on one core beside another run (the members trained window by window: 60 epochs,
# 14-20 minutes). The best chunked member on the validation flights (docs/evaluation.md, Speed).
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, valid: true, dropout: 0.1, width: 96, hidden: 192}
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
