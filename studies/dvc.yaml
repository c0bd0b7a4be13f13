# Variants of the study (docs/experiments.md, "Replicates and the paper's configuration"), each under
# its profile (profiles/<name>.yaml) into studies/<name>/:
#
#   dvc repro studies/dvc.yaml
#
# - the replicates (params.yaml: replicates) train everything learnt again under other seeds: their own
#   CAEs and features (studies/<name>/models/cae, studies/<name>/data/features), then every experiment;
# - the other studies (params.yaml: studies) train every experiment on the main study's CAE features;
# - fold-cae (params.yaml: fold_cae, profiles/fold-cae.yaml), the ablation of CAEs that never saw a test
#   frame: a channel-separated CAE per fold of one experiment, trained without that fold's test patterns,
#   and PVAE on each fold's own features.
# The recordings and datasets are the main study's. The main `dvc repro` never runs these stages; the
# report reads what they wrote. Each command is the main stage's with `--study <name>`.
vars:
  - ../params.yaml

stages:
  cae_train:
    matrix:
      study: ${replicates}
      dataset: [colours, shapes]
      kind: [regular, channel_separated]
    wdir: ..
    cmd: pvae --study ${item.study} --timing cae_train-${item.dataset}-${item.kind} cae train ${item.dataset} --kind ${item.kind}
    deps:
      - profiles/${item.study}.yaml
      - data/lerobot/${item.dataset}
      - data/raw/${item.dataset}  # the held-out frames' object masks are rendered from the recorded state
      - pipeline/vision/cae.py
      - pipeline/vision/frames.py
      - pipeline/vision/train.py
      - pipeline/vision/held_out.py
      - pipeline/vision/probe.py
      - pipeline/sim/masks.py
      - pipeline/sim/randomise.py
      - pipeline/sim/scene.py
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
      - pipeline/nets/fused_cell.cpp
    params:
      - numerics
      - cae
      - simulate
    outs:
      - studies/${item.study}/models/cae/${item.dataset}/${item.kind}.safetensors
      - studies/${item.study}/models/cae/${item.dataset}/${item.kind}.json
      - studies/${item.study}/reports/cae/${item.dataset}/${item.kind}/reconstructions.png:
          cache: false
    metrics:
      - studies/${item.study}/reports/timings/cae_train-${item.dataset}-${item.kind}.json:
          cache: false
    plots:
      - studies/${item.study}/reports/cae/${item.dataset}/${item.kind}/loss.csv:
          cache: false
          x: step
          y: loss

  cae_extract:
    matrix:
      study: ${replicates}
      dataset: [colours, shapes]
      kind: [regular, channel_separated]
    wdir: ..
    cmd: pvae --study ${item.study} --timing cae_extract-${item.dataset}-${item.kind} cae extract ${item.dataset} --kind ${item.kind}
    deps:
      - profiles/${item.study}.yaml
      - data/lerobot/${item.dataset}
      - studies/${item.study}/models/cae/${item.dataset}/${item.kind}.safetensors
      - studies/${item.study}/models/cae/${item.dataset}/${item.kind}.json
      - pipeline/vision
      - pipeline/formats/features.py
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
      - pipeline/nets/fused_cell.cpp
    params:
      - numerics
      - cae.extract_batch_size
    outs:
      - studies/${item.study}/data/features/${item.dataset}/${item.kind}.parquet
    metrics:
      - studies/${item.study}/reports/cae/${item.dataset}/${item.kind}/probe.json:
          cache: false
      - studies/${item.study}/reports/timings/cae_extract-${item.dataset}-${item.kind}.json:
          cache: false

  replicate_train:
    matrix:
      study: ${replicates}
      experiment: ${experiments}
    wdir: ..
    cmd: pvae --study ${item.study} --timing train-${item.experiment} train ${item.experiment}
    deps:
      - profiles/${item.study}.yaml
      - data/lerobot  # both datasets: DVC cannot look up the experiment's own here
      - studies/${item.study}/data/features
      - pipeline/learn/data.py
      - pipeline/learn/splits.py
      - pipeline/learn/runs.py
      - pipeline/learn/train.py
      - pipeline/learn/checkpoint.py
      - pipeline/learn/variants.py
      - pipeline/nets
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
    params:
      - numerics
      - model
      - bert
      - train
      - methods
      - experiments.${item.experiment}
    outs:
      - studies/${item.study}/models/${item.experiment}:
          persist: true
    metrics:
      - studies/${item.study}/reports/timings/train-${item.experiment}.json:
          cache: false

  replicate_evaluate:
    matrix:
      study: ${replicates}
      experiment: ${experiments}
    wdir: ..
    cmd: pvae --study ${item.study} --timing evaluate-${item.experiment} evaluate ${item.experiment}
    deps:
      - profiles/${item.study}.yaml
      - studies/${item.study}/models/${item.experiment}
      - data/lerobot  # both datasets: DVC cannot look up the experiment's own here
      - studies/${item.study}/data/features
      - pipeline/learn/evaluate.py
      - pipeline/learn/runs.py
      - pipeline/learn/splits.py
      - pipeline/learn/variants.py
      - pipeline/learn/data.py
      - pipeline/learn/checkpoint.py
      - pipeline/nets
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
    params:
      - numerics
    outs:
      - studies/${item.study}/reports/latents/${item.experiment}
      - studies/${item.study}/reports/metrics/${item.experiment}.json:
          cache: false
    metrics:
      - studies/${item.study}/reports/results/${item.experiment}.json:
          cache: false
      - studies/${item.study}/reports/timings/evaluate-${item.experiment}.json:
          cache: false

  train:
    matrix:
      study: ${studies}
      experiment: ${experiments}
    wdir: ..
    cmd: pvae --study ${item.study} --timing train-${item.experiment} train ${item.experiment}
    deps:
      - profiles/${item.study}.yaml
      - data/lerobot  # both datasets: DVC cannot look up the experiment's own here
      - data/features
      - pipeline/learn/data.py
      - pipeline/learn/splits.py
      - pipeline/learn/runs.py
      - pipeline/learn/train.py
      - pipeline/learn/checkpoint.py
      - pipeline/learn/variants.py
      - pipeline/nets
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
    params:
      - numerics
      - model
      - bert
      - train
      - methods
      - experiments.${item.experiment}
    outs:
      - studies/${item.study}/models/${item.experiment}:
          persist: true
    metrics:
      - studies/${item.study}/reports/timings/train-${item.experiment}.json:
          cache: false

  evaluate:
    matrix:
      study: ${studies}
      experiment: ${experiments}
    wdir: ..
    cmd: pvae --study ${item.study} --timing evaluate-${item.experiment} evaluate ${item.experiment}
    deps:
      - profiles/${item.study}.yaml
      - studies/${item.study}/models/${item.experiment}
      - data/lerobot  # both datasets: DVC cannot look up the experiment's own here
      - data/features
      - pipeline/learn/evaluate.py
      - pipeline/learn/runs.py
      - pipeline/learn/splits.py
      - pipeline/learn/variants.py
      - pipeline/learn/data.py
      - pipeline/learn/checkpoint.py
      - pipeline/nets
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
    params:
      - numerics
    outs:
      - studies/${item.study}/reports/latents/${item.experiment}
      - studies/${item.study}/reports/metrics/${item.experiment}.json:
          cache: false
    metrics:
      - studies/${item.study}/reports/results/${item.experiment}.json:
          cache: false
      - studies/${item.study}/reports/timings/evaluate-${item.experiment}.json:
          cache: false

  # each run's refusal rule and free-form benchmark, for the other configurations (the paper's among them)
  understand:
    matrix:
      study: ${studies}
      experiment: ${experiments}
    wdir: ..
    cmd: pvae --study ${item.study} --timing understand-${item.experiment} understand ${item.experiment}
    deps:
      - profiles/${item.study}.yaml
      - studies/${item.study}/models/${item.experiment}
      - data/lerobot  # both datasets: DVC cannot look up the experiment's own here
      - data/features
      - pipeline/learn/understand.py
      - pipeline/learn/understanding.py
      - pipeline/learn/freeform.py
      - pipeline/language.py
      - pipeline/learn/runs.py
      - pipeline/learn/data.py
      - pipeline/learn/checkpoint.py
      - pipeline/nets
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
    params:
      - numerics
    outs:
      - studies/${item.study}/reports/understanding/${item.experiment}.json:
          cache: false
    metrics:
      - studies/${item.study}/reports/timings/understand-${item.experiment}.json:
          cache: false

  fold_cae_train:
    matrix:
      fold: ${fold_cae.folds}
    wdir: ..
    cmd: pvae --study fold-cae --timing cae_train-${fold_cae.experiment}-fold-${item.fold} cae train ${fold_cae.dataset} --kind channel-separated --fold ${fold_cae.experiment}:${item.fold}
    deps:
      - profiles/fold-cae.yaml
      - data/lerobot/${fold_cae.dataset}
      - data/raw/${fold_cae.dataset}
      - pipeline/vision/cae.py
      - pipeline/vision/frames.py
      - pipeline/vision/train.py
      - pipeline/vision/held_out.py
      - pipeline/vision/probe.py
      - pipeline/sim/masks.py
      - pipeline/sim/randomise.py
      - pipeline/sim/scene.py
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
      - pipeline/nets/fused_cell.cpp
      - pipeline/learn/data.py
      - pipeline/learn/splits.py
      - pipeline/learn/runs.py
    params:
      - numerics
      - cae
      - simulate
      - fold_cae
      - experiments.${fold_cae.experiment}
    outs:
      - studies/fold-cae/models/cae/${fold_cae.dataset}/channel_separated-${fold_cae.experiment}-fold-${item.fold}.safetensors
      - studies/fold-cae/models/cae/${fold_cae.dataset}/channel_separated-${fold_cae.experiment}-fold-${item.fold}.json
      - studies/fold-cae/reports/cae/${fold_cae.dataset}/channel_separated-${fold_cae.experiment}-fold-${item.fold}/reconstructions.png:
          cache: false
    metrics:
      - studies/fold-cae/reports/timings/cae_train-${fold_cae.experiment}-fold-${item.fold}.json:
          cache: false
    plots:
      - studies/fold-cae/reports/cae/${fold_cae.dataset}/channel_separated-${fold_cae.experiment}-fold-${item.fold}/loss.csv:
          cache: false
          x: step
          y: loss

  fold_cae_extract:
    matrix:
      fold: ${fold_cae.folds}
    wdir: ..
    cmd: pvae --study fold-cae --timing cae_extract-${fold_cae.experiment}-fold-${item.fold} cae extract ${fold_cae.dataset} --kind channel-separated --fold ${fold_cae.experiment}:${item.fold}
    deps:
      - profiles/fold-cae.yaml
      - data/lerobot/${fold_cae.dataset}
      - studies/fold-cae/models/cae/${fold_cae.dataset}/channel_separated-${fold_cae.experiment}-fold-${item.fold}.safetensors
      - studies/fold-cae/models/cae/${fold_cae.dataset}/channel_separated-${fold_cae.experiment}-fold-${item.fold}.json
      - pipeline/vision
      - pipeline/formats/features.py
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
      - pipeline/nets/fused_cell.cpp
    params:
      - numerics
      - cae.extract_batch_size
    outs:
      - studies/fold-cae/data/features/${fold_cae.dataset}/channel_separated-${fold_cae.experiment}-fold-${item.fold}.parquet
    metrics:
      - studies/fold-cae/reports/cae/${fold_cae.dataset}/channel_separated-${fold_cae.experiment}-fold-${item.fold}/probe.json:
          cache: false
      - studies/fold-cae/reports/timings/cae_extract-${fold_cae.experiment}-fold-${item.fold}.json:
          cache: false

  fold_cae_models:
    wdir: ..
    cmd: pvae --study fold-cae --timing train-${fold_cae.experiment} train ${fold_cae.experiment}
    deps:
      - profiles/fold-cae.yaml
      - data/lerobot/${fold_cae.dataset}
      - studies/fold-cae/data/features
      - pipeline/learn/data.py
      - pipeline/learn/splits.py
      - pipeline/learn/runs.py
      - pipeline/learn/train.py
      - pipeline/learn/checkpoint.py
      - pipeline/learn/variants.py
      - pipeline/nets
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
    params:
      - numerics
      - model
      - train
      - methods
      - fold_cae
      - experiments.${fold_cae.experiment}
    outs:
      - studies/fold-cae/models/${fold_cae.experiment}:
          persist: true
    metrics:
      - studies/fold-cae/reports/timings/train-${fold_cae.experiment}.json:
          cache: false

  fold_cae_evaluate:
    wdir: ..
    cmd: pvae --study fold-cae --timing evaluate-${fold_cae.experiment} evaluate ${fold_cae.experiment}
    deps:
      - profiles/fold-cae.yaml
      - studies/fold-cae/models/${fold_cae.experiment}
      - data/lerobot/${fold_cae.dataset}
      - studies/fold-cae/data/features
      - pipeline/learn/evaluate.py
      - pipeline/learn/data.py
      - pipeline/learn/splits.py
      - pipeline/learn/runs.py
      - pipeline/learn/variants.py
      - pipeline/learn/checkpoint.py
      - pipeline/nets
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
    params:
      - numerics
    outs:
      - studies/fold-cae/reports/latents/${fold_cae.experiment}
      - studies/fold-cae/reports/metrics/${fold_cae.experiment}.json:
          cache: false
    metrics:
      - studies/fold-cae/reports/results/${fold_cae.experiment}.json:
          cache: false
      - studies/fold-cae/reports/timings/evaluate-${fold_cae.experiment}.json:
          cache: false
