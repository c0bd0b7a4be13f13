# The study as a DVC pipeline: `dvc repro` regenerates everything from params.yaml.
stages:
  simulate:
    foreach: ${datasets}
    do:
      cmd: pvae simulate ${key}
      # pipeline/config.py is left out on purpose: every knob is set in params.yaml (tracked
      # below), so adding a section for a later stage must not re-simulate.
      deps:
        - pipeline/sim
        - pipeline/formats/mcap_episode.py
        - pipeline/episode.py
        - pipeline/language.py
        - pipeline/poses.py
      params:
        - simulate
        - datasets.${key}
      outs:
        - data/raw/${key}

  convert:
    foreach: ${datasets}
    do:
      cmd: pvae convert ${key}
      deps:
        - data/raw/${key}
        - pipeline/formats/convert.py
        - pipeline/formats/lerobot.py
        - pipeline/formats/stats.py
        - pipeline/formats/mcap_episode.py
      params:
        - convert
      outs:
        - data/lerobot/${key}
