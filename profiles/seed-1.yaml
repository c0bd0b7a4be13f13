# The study again with another seed of every run's initialisation and batch draws (train.seed; the main study's
# is 0): one of the variants of studies/dvc.yaml, run with `pvae --study seed-1` into studies/seed-1/.
train: {seed: 1}
