# The study as a DVC pipeline: `dvc repro` regenerates everything from params.yaml.
stages:
  simulate:
    foreach: ${datasets}
    do:
      cmd: pvae simulate ${key}
      deps:
        - pipeline/sim
        - pipeline/formats/mcap_episode.py
        - pipeline/episode.py
        - pipeline/language.py
        - pipeline/config.py
      params:
        - simulate
        - datasets.${key}
      outs:
        - data/raw/${key}
