# The words and things the study's scenes are made of: verbs by their motion, colours by their shade, shapes by
# their parts. A project adds its own in params.yaml (`verbs`, `colours`, `shapes`: the same fields); these are
# the built-in ones (pipeline/registry.py). Each word has one synonym: every description has 2**3 alternatives.

verbs:                     # direction: where the target moves, seen from the robot (the hand starts on the far side)
  push: {synonym: move-up, direction: away}
  pull: {synonym: move-down, direction: towards}
  slide: {synonym: move-sideways, direction: outwards}   # away from the row's middle: a left-half object to the left

speeds: {slowly: unhurriedly, fast: quickly}   # the adverb of each speed and its synonym

# The paper's six cube colours (Table 2) first, then further colours for new datasets.
colours:
  red: {synonym: scarlet, rgb: [0.85, 0.1, 0.1]}
  green: {synonym: harlequin, rgb: [0.1, 0.7, 0.15]}
  blue: {synonym: azure, rgb: [0.1, 0.2, 0.85]}
  yellow: {synonym: blonde, rgb: [0.95, 0.85, 0.1]}
  cyan: {synonym: greenish-blue, rgb: [0.1, 0.8, 0.85]}
  violet: {synonym: purple, rgb: [0.55, 0.15, 0.8]}
  orange: {synonym: amber, rgb: [0.95, 0.5, 0.05]}
  pink: {synonym: rose, rgb: [0.95, 0.45, 0.65]}
  white: {synonym: ivory, rgb: [0.95, 0.95, 0.95]}
  black: {synonym: ebony, rgb: [0.08, 0.08, 0.08]}
  brown: {synonym: chocolate, rgb: [0.45, 0.25, 0.1]}
  grey: {synonym: silver, rgb: [0.5, 0.5, 0.5]}

# The paper's six toys (Experiment 1c), then further shapes for new datasets. Each is built from pybullet's
# primitives (half extents of a box, radius and height of a cylinder, radius of a sphere), placed from the table
# top (at: x forward, y left, z up; m); collision: the half extents of the upright box that moves it (so a duck
# slides, never rolls); shade multiplies the object's colour, for contrast between parts.
shapes:
  cube:
    synonym: block
    collision: [0.02, 0.02, 0.02]
    parts:
      - {box: [0.02, 0.02, 0.02], at: [0.0, 0.0, 0.02]}
  car:
    synonym: automobile
    collision: [0.022, 0.03, 0.021]
    parts:
      - {box: [0.018, 0.03, 0.009], at: [0.0, 0.0, 0.017]}
      - {box: [0.016, 0.016, 0.008], at: [0.0, -0.003, 0.034], shade: 0.8}
      - {cylinder: [0.008, 0.006], at: [-0.019, -0.018, 0.008], euler: [0.0, 1.5708, 0.0], shade: 0.35}
      - {cylinder: [0.008, 0.006], at: [-0.019, 0.018, 0.008], euler: [0.0, 1.5708, 0.0], shade: 0.35}
      - {cylinder: [0.008, 0.006], at: [0.019, -0.018, 0.008], euler: [0.0, 1.5708, 0.0], shade: 0.35}
      - {cylinder: [0.008, 0.006], at: [0.019, 0.018, 0.008], euler: [0.0, 1.5708, 0.0], shade: 0.35}
  duck:
    synonym: waterbird
    collision: [0.02, 0.019, 0.027]
    parts:
      - {sphere: [0.019], at: [0.0, 0.0, 0.019]}
      - {sphere: [0.012], at: [0.01, 0.0, 0.043]}
      - {box: [0.007, 0.005, 0.003], at: [0.024, 0.0, 0.042], shade: 0.6}
      - {box: [0.008, 0.004, 0.004], at: [-0.02, 0.0, 0.026]}
  cup:
    synonym: mug
    collision: [0.019, 0.026, 0.018]
    parts:
      - {cylinder: [0.019, 0.036], at: [0.0, 0.0, 0.018]}
      - {cylinder: [0.016, 0.002], at: [0.0, 0.0, 0.0365], shade: 0.5}
      - {box: [0.004, 0.003, 0.012], at: [0.0, -0.023, 0.02]}
  glass:
    synonym: drinking-container
    collision: [0.016, 0.016, 0.026]
    parts:
      - {cylinder: [0.013, 0.004], at: [0.0, 0.0, 0.002]}
      - {cylinder: [0.004, 0.018], at: [0.0, 0.0, 0.013]}
      - {cylinder: [0.016, 0.03], at: [0.0, 0.0, 0.037], shade: 0.85}
  house:
    synonym: home
    collision: [0.021, 0.023, 0.022]
    parts:
      - {box: [0.02, 0.02, 0.016], at: [0.0, 0.0, 0.016]}
      - {box: [0.0142, 0.023, 0.0142], at: [0.0, 0.0, 0.032], euler: [0.0, 0.7854, 0.0], shade: 0.55}
      - {box: [0.001, 0.006, 0.01], at: [-0.0205, 0.0, 0.01], shade: 0.4}
  lego:
    synonym: brick
    collision: [0.031, 0.016, 0.015]
    parts:
      - {box: [0.031, 0.016, 0.012], at: [0.0, 0.0, 0.012]}
      # studs at x = -0.0235 + 0.0157 i, as computed
      - {cylinder: [0.0048, 0.006], at: [-0.0235, -0.0079, 0.027]}
      - {cylinder: [0.0048, 0.006], at: [-0.0235, 0.0079, 0.027]}
      - {cylinder: [0.0048, 0.006], at: [-0.007800000000000001, -0.0079, 0.027]}
      - {cylinder: [0.0048, 0.006], at: [-0.007800000000000001, 0.0079, 0.027]}
      - {cylinder: [0.0048, 0.006], at: [0.007899999999999997, -0.0079, 0.027]}
      - {cylinder: [0.0048, 0.006], at: [0.007899999999999997, 0.0079, 0.027]}
      - {cylinder: [0.0048, 0.006], at: [0.023599999999999996, -0.0079, 0.027]}
      - {cylinder: [0.0048, 0.006], at: [0.023599999999999996, 0.0079, 0.027]}
  can:
    synonym: tin
    collision: [0.018, 0.018, 0.0225]
    parts:
      - {cylinder: [0.018, 0.045], at: [0.0, 0.0, 0.0225]}
      - {cylinder: [0.0182, 0.003], at: [0.0, 0.0, 0.044], shade: 0.6}
