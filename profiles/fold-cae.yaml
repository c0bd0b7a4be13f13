# The ablation of CAEs that never saw a test frame (docs/experiments.md, "CAEs without test frames"): the
# experiment of params.yaml's fold_cae again with PVAE + channel-separated CAE alone, each fold's runs on the
# features of a CAE trained without a frame of that fold's test patterns (pvae-cs-fold: cae per_fold),
# to set beside the main study's pvae-cs, whose one CAE trained on every recorded episode. Its CAEs are
# its own (of the main study's cae.seed), and so are their features: studies/fold-cae/models/cae/ and
# studies/fold-cae/data/features/. studies/dvc.yaml runs it.
cae: {seed: 0}
experiments: {exp1c: {methods: [pvae-cs-fold]}}
