# The same study in a few minutes (`make quick`, or `pvae profile quick` for the `dvc exp run`
# command): one recording per pattern, short CAE and PVAE training, 2 folds. The numbers show the
# pipeline working end to end, not the paper's results.
datasets:
  colours: {repetitions: 1}
  shapes: {repetitions: 1}
cae: {iterations: 100, held_out_repetitions: 0}  # one repetition: none to hold out
train: {iterations: 100, schedule_steps: 200, warmup: 20, checkpoint_every: 1000}
experiments:
  exp1a: {folds: 2}
  exp1b: {folds: 2}
  exp1c: {folds: 2}
fold_cae: {folds: [0, 1]}  # the ablation's folds: the experiment's two
corpus:
  experiments:
    original-exp1b: {folds: 2}
    original-exp1c: {folds: 2}
