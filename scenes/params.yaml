# The scaling experiment (scenes/dvc.yaml; docs/experiments.md, "Scenes beyond the paper"): PVAE and PRAE on the
# channel-separated CAE's features as the row on the table grows from two objects to four, with domain
# randomisation off and on. A project of its own: every key left out here is the study's value
# (pipeline/config, the same as ../params.yaml), and its data/, models/ and reports/ are under scenes/.
#
#   dvc repro scenes/dvc.yaml
#
# Every dataset has the same four colours, verbs and speed, and two recordings of each pattern; only the row's
# length and the randomisation differ. Its budgets are smaller than the study's so that the six experiments run
# in about an hour on 2 cores: the same for every row and method.

datasets:
  two: {groups: [[red, green, blue, yellow]], objects_per_scene: 2, speeds: [fast], repetitions: 2, seed: 21}
  three: {groups: [[red, green, blue, yellow]], objects_per_scene: 3, speeds: [fast], repetitions: 2, seed: 31}
  four: {groups: [[red, green, blue, yellow]], objects_per_scene: 4, speeds: [fast], repetitions: 2, seed: 41}
  two-randomised:
    {groups: [[red, green, blue, yellow]], objects_per_scene: 2, speeds: [fast], repetitions: 2, seed: 22,
     randomise: &randomise {light_direction_deg: 30.0, light_intensity: [0.8, 1.2], light_colour: 0.15,
                            table_colour: 0.1, table_texture: true, camera_position_m: 0.005, camera_rotation_deg: 1.5,
                            object_scale: [0.9, 1.1], object_mass: [0.04, 0.06], object_friction: [0.45, 0.55]}}
  three-randomised:
    {groups: [[red, green, blue, yellow]], objects_per_scene: 3, speeds: [fast], repetitions: 2, seed: 32,
     randomise: *randomise}
  four-randomised:
    {groups: [[red, green, blue, yellow]], objects_per_scene: 4, speeds: [fast], repetitions: 2, seed: 42,
     randomise: *randomise}

cae: {iterations: 800, frames_per_episode: 4}

train: {iterations: 600, schedule_steps: 600, warmup: 60}

methods:
  prae-cs: {model: prae, features: channel_separated, alpha: 1.0, reverse_input: true}  # the study's settings
  pvae-cs: {model: pvae, features: channel_separated}

experiments:  # one per dataset, of the same name
  two: {dataset: two, methods: [prae-cs, pvae-cs], split: folds, folds: 2}
  three: {dataset: three, methods: [prae-cs, pvae-cs], split: folds, folds: 2}
  four: {dataset: four, methods: [prae-cs, pvae-cs], split: folds, folds: 2}
  two-randomised: {dataset: two-randomised, methods: [prae-cs, pvae-cs], split: folds, folds: 2}
  three-randomised: {dataset: three-randomised, methods: [prae-cs, pvae-cs], split: folds, folds: 2}
  four-randomised: {dataset: four-randomised, methods: [prae-cs, pvae-cs], split: folds, folds: 2}

execute:
  closed_loop_per_action: 2   # test patterns of each action a fold, each driven from the live camera
  closed_loop_kinds: standard
  robustness: {experiments: []}
