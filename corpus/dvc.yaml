# The study on the authors' released corpus (docs/experiments.md, "The authors' corpus"): the joints
# of NICO in their Blender simulation, their CAE's visual features and their descriptions, read from a clone of
# their public repository that is never committed:
#
#   git clone https://github.com/oo222bs/PVAE-BERT corpus/PVAE-BERT
#   dvc repro corpus/dvc.yaml
#
# Commands run in corpus/, so every output lands under corpus/{data,models,reports} and nothing of the
# main pipeline depends on it: `dvc repro` never needs the corpus. The settings are params.yaml's
# (`corpus:` and the methods it names).
vars:
  - ../params.yaml

stages:
  import:
    foreach: ${corpus.datasets}
    do:
      cmd: pvae --timing import-${key} import-corpus ${corpus.root}/${item.folder} --name ${key}
        --named-by ${item.named_by} --params ../params.yaml
      deps:
        - ${corpus.root}/${item.folder}
        - ../pipeline/formats/card.py
        - ../pipeline/formats/corpus.py
        - ../pipeline/formats/corpus_index
        - ../pipeline/formats/lerobot.py
        - ../pipeline/formats/png.py
        - ../pipeline/formats/writer.py
        - ../pipeline/formats/features.py
      params:
        - ../params.yaml:
            - corpus.datasets.${key}
      outs:
        - data/lerobot/${key}
        - data/features/${key}/original.parquet
      metrics:
        - reports/timings/import-${key}.json:
            cache: false

  train:
    foreach: ${corpus.experiments}
    do:
      cmd: pvae --timing train-${key} train ${key} --params ../params.yaml
      deps:
        - data/lerobot/${item.dataset}
        - data/features/${item.dataset}
        - ../pipeline/learn/data.py
        - ../pipeline/learn/splits.py
        - ../pipeline/learn/runs.py
        - ../pipeline/learn/train.py
        - ../pipeline/learn/checkpoint.py
        - ../pipeline/learn/variants.py
        - ../pipeline/nets
        - ../pipeline/threads.py
        - ../pipeline/numerics.py
        - ../pipeline/kernels.py
      params:
        - ../params.yaml:
            - numerics
            - model
            - bert
            - train
            - methods
            - corpus.experiments.${key}
      outs:
        - models/${key}:
            persist: true
      metrics:
        - reports/timings/train-${key}.json:
            cache: false
      plots:
        - reports/train/${key}.csv:
            cache: false
            x: step
            y: total

  evaluate:
    foreach: ${corpus.experiments}
    do:
      cmd: pvae --timing evaluate-${key} evaluate ${key} --params ../params.yaml
      deps:
        - models/${key}
        - data/lerobot/${item.dataset}
        - data/features/${item.dataset}
        - ../pipeline/learn/evaluate.py
        - ../pipeline/learn/runs.py
        - ../pipeline/learn/splits.py
        - ../pipeline/learn/variants.py
        - ../pipeline/learn/data.py
        - ../pipeline/learn/checkpoint.py
        - ../pipeline/nets
        - ../pipeline/threads.py
        - ../pipeline/numerics.py
        - ../pipeline/kernels.py
      params:
        - ../params.yaml:
            - numerics
      outs:
        - reports/latents/${key}
        - reports/metrics/${key}.json:
            cache: false
      metrics:
        - reports/results/${key}.json:
            cache: false
        - reports/timings/evaluate-${key}.json:
            cache: false
