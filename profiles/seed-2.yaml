# The study again with another seed of everything learnt (the main study's are 0): the CAEs' initialisation
# and batches (cae.seed), so this replicate trains CAEs and extracts features of its own, and every run's
# initialisation and batch draws (train.seed). One of the replicates of studies/dvc.yaml, run with
# `pvae --study seed-2` into studies/seed-2/ (its features in studies/seed-2/data/features/).
cae: {seed: 2}
train: {seed: 2}
