# The paper's 2D CNN (PAPER.md) on the same data and CPU budget as one shipped member (data/main-wide,
# one core beside another run, 20 minutes).
# Deviations, forced by the budget: Adam at 1e-4 (the paper's 1e-5 / 1e-6 for 300-1000 epochs does
# not move in a few CPU minutes); the log-variance head (NLL on a detached mean) is extra and
# leaves the MSE fit of the mean as in the paper.
model: paper
rotor_channel: rpm
epochs: 1000
batch: 64
lr: 0.0001
l2: 0.001            # L2 1e-3 on the conv kernels (Keras kernel_regularizer)
nll_weight: 0.1
output_scale: 0.1
stride: 10
split: flight
val_frac: 0.15
test_frac: 0.2
seed: 0
threads: 1
max_minutes: 20.0
train_only: ["wide-"]
lr_schedule: none
