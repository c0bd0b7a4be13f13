# The study as a DVC pipeline: `dvc repro` regenerates everything from params.yaml.
stages:
  simulate:
    foreach: ${datasets}
    do:
      cmd: pvae --timing simulate-${key} simulate ${key}
      # pipeline/config/ is left out on purpose: every knob is set in params.yaml (tracked
      # below), so adding a section for a later stage must not re-simulate.
      deps:  # the recorder's modules (the environment, the masks and the preview do not make recordings)
        - pipeline/sim/assets
        - pipeline/sim/actions.py
        - pipeline/sim/bullet.py
        - pipeline/sim/cli.py
        - pipeline/sim/dataset.py
        - pipeline/sim/objects.py
        - pipeline/sim/randomise.py
        - pipeline/sim/recorder.py
        - pipeline/sim/robot.py
        - pipeline/sim/scene.py
        - pipeline/formats/mcap_episode.py
        - pipeline/episode.py
        - pipeline/language.py
        - pipeline/outcome.py  # the check every episode must pass; its thresholds go into the manifest
        - pipeline/poses.py
        - pipeline/registry.py  # the verbs' motions, the colours and shapes (the built-in ones: the yaml below)
        - pipeline/defaults/registry.yaml
        - pipeline/schema.py
      params:
        - simulate
        - datasets.${key}
        - verbs  # a project's own (the study declares none): declaring one re-records every dataset, the safe side
        - colours
        - shapes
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
        - pipeline/formats/card.py
        - pipeline/formats/checksums.py
        - pipeline/formats/convert.py
        - pipeline/formats/lerobot.py
        - pipeline/formats/png.py
        - pipeline/formats/video.py
        - pipeline/formats/writer.py
        - pipeline/formats/stats.py
        - pipeline/formats/mcap_episode.py
        - pipeline/outcome.py  # next.success per frame, along the verb's direction
        - pipeline/registry.py
        - pipeline/defaults/registry.yaml
        - pipeline/schema.py
      params:
        - convert
      outs:
        - data/lerobot/${key}
      metrics:
        - reports/timings/convert-${key}.json:
            cache: false

  cae_train:
    matrix:
      dataset: [colours, shapes]
      kind: [regular, channel_separated]
    cmd: pvae --timing cae_train-${item.dataset}-${item.kind} cae train ${item.dataset} --kind ${item.kind}
    deps:
      - data/lerobot/${item.dataset}
      - data/raw/${item.dataset}  # the held-out frames' object masks are rendered from the recorded state
      - pipeline/vision/cae.py
      - pipeline/vision/frames.py
      - pipeline/vision/train.py
      - pipeline/vision/held_out.py
      - pipeline/vision/probe.py
      - pipeline/sim/masks.py
      - pipeline/sim/randomise.py  # a randomised dataset's masks: the recording's drawn scene
      - pipeline/sim/scene.py
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
      - pipeline/nets/fused_cell.cpp  # the portable products (kernels.py builds it)
    params:
      - numerics
      - cae
      - simulate  # the masks' scene is built again with it (the recordings, a dep too, hold its effects)
    outs:
      - models/cae/${item.dataset}/${item.kind}.safetensors
      - models/cae/${item.dataset}/${item.kind}.json
      - reports/cae/${item.dataset}/${item.kind}/reconstructions.png:
          cache: false
    metrics:
      - reports/timings/cae_train-${item.dataset}-${item.kind}.json:
          cache: false
    plots:
      - reports/cae/${item.dataset}/${item.kind}/loss.csv:
          cache: false
          x: step
          y: loss

  cae_extract:
    matrix:
      dataset: [colours, shapes]
      kind: [regular, channel_separated]
    cmd: pvae --timing cae_extract-${item.dataset}-${item.kind} cae extract ${item.dataset} --kind ${item.kind}
    deps:
      - data/lerobot/${item.dataset}
      - models/cae/${item.dataset}/${item.kind}.safetensors
      - models/cae/${item.dataset}/${item.kind}.json
      - pipeline/vision
      - pipeline/formats/features.py
      - pipeline/threads.py
      - pipeline/numerics.py
      - pipeline/kernels.py
      - pipeline/nets/fused_cell.cpp  # the portable products (kernels.py builds it)
    params:
      - numerics
      - cae.extract_batch_size
    outs:
      - data/features/${item.dataset}/${item.kind}.parquet
    metrics:
      - reports/cae/${item.dataset}/${item.kind}/probe.json:
          cache: false
      - reports/timings/cae_extract-${item.dataset}-${item.kind}.json:
          cache: false

  train:
    foreach: ${experiments}
    do:
      cmd: pvae --timing train-${key} train ${key}
      deps:
        - data/lerobot/${item.dataset}
        - data/features/${item.dataset}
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
        - pipeline/learn/evaluate.py
        - pipeline/learn/runs.py  # the runs and their splits; the settings each model was trained with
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
        - reports/latents/${key}
        - reports/metrics/${key}.json:  # every fold, split and description kind: what the report reads
            cache: false
      metrics:
        - reports/results/${key}.json:  # the headline numbers: dvc metrics show / diff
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
        - reports/understanding/${key}.json:  # each run's refusal rule, its free-form benchmark and trade-off curve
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
        - reports/understanding/${key}.json  # each run's refusal rule: a refused command moves nothing
        - pipeline/learn/understand.py
        - pipeline/learn/understanding.py
        - pipeline/learn/execute.py
        - pipeline/learn/closed_loop.py
        - pipeline/learn/evaluate.py
        - pipeline/learn/variants.py
        - pipeline/nets
        - pipeline/outcome.py  # the environment's check
        - pipeline/sim
        - pipeline/vision/cae.py
        - pipeline/vision/train.py
        - pipeline/threads.py
        - pipeline/numerics.py
        - pipeline/kernels.py
      params:
        - numerics
        - simulate
        - execute
      outs:
        - reports/execution/${key}.json:
            cache: false
      metrics:
        - reports/results/${key}-execution.json:
            cache: false
        - reports/timings/execute-${key}.json:
            cache: false

  # The report also reads studies/*/reports and corpus/reports where they exist; they are not deps, so that
  # dvc repro never runs those pipelines: after them, dvc repro -f -s report (docs/experiments.md).
  report:
    cmd: pvae report
    deps:
      - params.yaml
      - reports/metrics
      - reports/execution
      - reports/understanding
      - reports/latents
      - reports/timings
      - reports/train
      - reports/cae
      - reports/selection  # pvae select's results (committed, no stage writes them)
      - models/exp2
      - data/lerobot
      - data/features
      - pipeline/report
    outs:
      - reports/report.md:
          cache: false
      - reports/report.html:
          cache: false
      - reports/figures:
          cache: false
