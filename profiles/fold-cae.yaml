# The ablation of CAEs that never saw a test frame (docs/experiments.md, "CAEs without test frames"): the
# experiment of params.yaml's fold_cae again with PVAE + channel-separated CAE alone, each fold's runs on the
# features of a CAE trained without a frame of that fold's test patterns (pvae-cs-fold: cae per_fold, with
# pvae-cs's initialisation and batch draws), to set beside the main study's pvae-cs, whose one CAE trained on
# every recorded episode. Its CAEs (of the main study's cae settings) and their features are its own:
# studies/fold-cae/models/cae/ and studies/fold-cae/data/features/. studies/dvc.yaml runs it.
experiments: {exp1c: {methods: [pvae-cs-fold]}}
