# Variants of the study (docs/experiments.md, "Seeds and the paper's configuration"): every experiment
# trained and evaluated again under each profile of `studies` in params.yaml, on the main study's data,
# into studies/<profile>/models/ and studies/<profile>/reports/:
#
#   dvc repro studies/dvc.yaml
#
# The main `dvc repro` never runs these stages; the report reads what they wrote. Each command is the
# main stage's with `--study <profile>` (the params with profiles/<profile>.yaml applied).
vars:
  - ../params.yaml

stages:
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
