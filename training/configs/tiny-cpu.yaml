# A tiny CPU variant: a smoke run in well under a minute on any data set.
model: compact
epochs: 3
batch: 64
lr: 0.003
stride: 20
max_train_windows: 2000
threads: 1
max_minutes: 1.0
