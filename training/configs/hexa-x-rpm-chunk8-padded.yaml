# The shipped RPM members' network as it is (hexa-x-rpm-cgfree.yaml: padded) trained in chunks
# (session 7): chunks of 8 windows 0.8 s apart, each convolution run once over the chunk and the
# few outputs that read a window's padding computed for each window (CompactCNN.forward_chunks:
# the same function as window by window), 64 chunks a step (512 windows), learning rate 0.004,
# 200 epochs or the 25-minute budget of one window-by-window member.
model: compact
model_extra: {feature_index: [3, 4, 6, 7, 8, 9, 10, 11], cg_free: true, dropout: 0.1, width: 96, hidden: 192}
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
