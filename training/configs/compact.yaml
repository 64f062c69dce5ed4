# The compact temporal CNN (training.model.CompactCNN): the default network.
model: compact
epochs: 40
batch: 64
lr: 0.002
nll_weight: 0.1
output_scale: 0.1
stride: 5            # one training window every 0.5 s of flight
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 0           # all cores
max_minutes: 6.0     # the CPU budget; paper.yaml gets the same
