# The scaling experiment (docs/experiments.md, "Scenes beyond the paper"): rows of two, three and four objects,
# with domain randomisation off and on, each recorded, converted, seen through its own channel-separated CAE and
# learnt by PRAE and PVAE; action->language, and language->action executed open loop and in closed loop.
#
#   dvc repro scenes/dvc.yaml
#
# Commands run in scenes/, with scenes/params.yaml: every output lands under scenes/{data,models,reports} and
# nothing of the main pipeline depends on it. Its table is scenes/reports/scenes.md (the last stage); `pvae
# report` (the main pipeline's) reads scenes/reports too: after this pipeline, `dvc repro -f -s report`.
stages:
  simulate:
    foreach: ${datasets}
    do:
      cmd: pvae --timing simulate-${key} simulate ${key}
      deps:
        - ../pipeline/sim
        - ../pipeline/formats/mcap_episode.py
        - ../pipeline/config
        - ../pipeline/defaults/registry.yaml
        - ../pipeline/registry.py
        - ../pipeline/episode.py
        - ../pipeline/language.py
        - ../pipeline/outcome.py
        - ../pipeline/poses.py
        - ../pipeline/schema.py
      params:
        - datasets.${key}
      outs:
        - data/raw/${key}
      metrics:
        - reports/timings/simulate-${key}.json:
            cache: false

  convert:
    foreach: ${datasets}
    do:
      cmd: pvae --timing convert-${key} convert ${key}
      deps:
        - data/raw/${key}
        - ../pipeline/formats
        - ../pipeline/outcome.py
        - ../pipeline/schema.py
      outs:
        - data/lerobot/${key}
      metrics:
        - reports/timings/convert-${key}.json:
            cache: false

  cae_train:
    foreach: ${datasets}
    do:
      cmd: pvae --timing cae_train-${key} cae train ${key} --kind channel_separated
      deps:
        - data/lerobot/${key}
        - data/raw/${key}  # the held-out frames' object masks are rendered from the recorded state
        - ../pipeline/vision
        - ../pipeline/sim
        - ../pipeline/threads.py
        - ../pipeline/numerics.py
        - ../pipeline/kernels.py
        - ../pipeline/nets/fused_cell.cpp
      params:
        - cae
      outs:
        - models/cae/${key}/channel_separated.safetensors
        - models/cae/${key}/channel_separated.json
        - reports/cae/${key}/channel_separated/reconstructions.png:
            cache: false
      metrics:
        - reports/timings/cae_train-${key}.json:
            cache: false
      plots:
        - reports/cae/${key}/channel_separated/loss.csv:
            cache: false
            x: step
            y: loss

  cae_extract:
    foreach: ${datasets}
    do:
      cmd: pvae --timing cae_extract-${key} cae extract ${key} --kind channel_separated
      deps:
        - data/lerobot/${key}
        - models/cae/${key}/channel_separated.safetensors
        - models/cae/${key}/channel_separated.json
        - ../pipeline/vision
        - ../pipeline/formats/features.py
        - ../pipeline/threads.py
        - ../pipeline/numerics.py
        - ../pipeline/kernels.py
        - ../pipeline/nets/fused_cell.cpp
      outs:
        - data/features/${key}/channel_separated.parquet
      metrics:
        - reports/cae/${key}/channel_separated/probe.json:
            cache: false
        - reports/timings/cae_extract-${key}.json:
            cache: false

  train:
    foreach: ${experiments}
    do:
      cmd: pvae --timing train-${key} train ${key}
      deps:
        - data/lerobot/${item.dataset}
        - data/features/${item.dataset}
        - ../pipeline/learn
        - ../pipeline/nets
        - ../pipeline/threads.py
        - ../pipeline/numerics.py
        - ../pipeline/kernels.py
      params:
        - train
        - methods
        - experiments.${key}
      outs:
        - models/${key}:
            persist: true  # keeps a killed run's checkpoint, so the next repro resumes it
      metrics:
        - reports/timings/train-${key}.json:
            cache: false
      plots:
        - reports/train/${key}.csv:
            cache: false
            x: step
            y: total

  evaluate:
    foreach: ${experiments}
    do:
      cmd: pvae --timing evaluate-${key} evaluate ${key}
      deps:
        - models/${key}
        - data/lerobot/${item.dataset}
        - data/features/${item.dataset}
        - ../pipeline/learn
        - ../pipeline/nets
      outs:
        - reports/latents/${key}
        - reports/metrics/${key}.json:
            cache: false
      metrics:
        - reports/results/${key}.json:
            cache: false
        - reports/timings/evaluate-${key}.json:
            cache: false

  understand:
    foreach: ${experiments}
    do:
      cmd: pvae --timing understand-${key} understand ${key}
      deps:
        - models/${key}
        - data/lerobot/${item.dataset}
        - data/features/${item.dataset}
        - ../pipeline/learn
        - ../pipeline/nets
        - ../pipeline/language.py
      outs:
        - reports/understanding/${key}.json:
            cache: false
      metrics:
        - reports/timings/understand-${key}.json:
            cache: false

  execute:
    foreach: ${experiments}
    do:
      cmd: pvae --timing execute-${key} execute ${key}
      deps:
        - models/${key}
        - models/cae/${item.dataset}  # the closed loop sees through the run's CAE
        - data/lerobot/${item.dataset}
        - data/features/${item.dataset}
        - reports/understanding/${key}.json
        - ../pipeline/learn
        - ../pipeline/nets
        - ../pipeline/sim
        - ../pipeline/vision
        - ../pipeline/outcome.py
      params:
        - execute
      outs:
        - reports/execution/${key}.json:
            cache: false
      metrics:
        - reports/results/${key}-execution.json:
            cache: false
        - reports/timings/execute-${key}.json:
            cache: false

  report:
    cmd: pvae scenes-report
    deps:
      - reports/results  # every experiment's evaluate and execute results
      - ../pipeline/report/scenes.py
    outs:
      - reports/scenes.md:
          cache: false
