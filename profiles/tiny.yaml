# The smallest pipeline that runs every stage (tests/test_pipeline.py runs `dvc repro` with it):
# three objects per dataset, FAST actions only, a handful of optimiser steps.
datasets:
  colours: {groups: [[red, green, blue]], repetitions: 1, speeds: [fast]}
  shapes: {groups: [[house, cup, car]], repetitions: 1, speeds: [fast]}
cae: {iterations: 4, batch_size: 8, frames_per_episode: 2, log_every: 2, held_out_repetitions: 0}  # one repetition: none to hold out
train: {iterations: 4, schedule_steps: 8, warmup: 1, batch_size: 8, log_every: 2, checkpoint_every: 1000}
experiments:
  exp1a: {folds: 2}
  exp1b: {folds: 2}
  exp1c: {folds: 2}
  exp2: {split: folds, folds: 2}
execute: {robustness: {shifts: [{position_m: 0.04, yaw_deg: 40}]}}  # one point of the curve
fold_cae: {folds: [0, 1]}  # the ablation's folds: the experiment's two
corpus:
  experiments:
    original-exp1b: {folds: 2}
    original-exp1c: {folds: 2}
