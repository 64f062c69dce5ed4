# Protocol (b): compact on the paper's random window split (only to compare with the paper).
model: compact
epochs: 40
batch: 64
lr: 0.002
stride: 5
split: random
val_frac: 0.1
test_frac: 0.2
threads: 0
max_minutes: 6.0
