"""Language→action, executed: each test item's generated trajectory run open-loop in its recorded scene.

The paper judged language→action by joint error only. Here, for every trained run, the joints the
action decoder generates from the description are mapped back to radians and executed as joint
targets in the episode's scene, rebuilt from the episode's seed so the objects stand where they
stood. The recorder's outcome check judges the result: the named object moved the named way by at
least ``simulate.check.min_displacement``, the other stayed put. Two protocols:

- ``first_frame`` (the standard description): the decoder fed only the scene before the motion (the
  first frame's features) for the steps of the speed it decodes itself: what the model understood.
- every description kind it can read (:mod:`pipeline.learn.variants`), the decoder fed the recorded
  episode's frames, as in training: a replay, which every method passes when the frames show the arm
  moving, so a ceiling of the protocol rather than a measure of understanding.

- ``closed_loop`` (``execute.closed_loop_per_action`` test patterns of each action a fold): the run drives
  the arm in a fresh scene of the pattern from its own camera, step by step (:mod:`pipeline.learn.closed_loop`):
  what a robot would do with the command. Labelled ``closed_loop`` for the standard description,
  ``closed_loop:<kind>`` for the other kinds it reads (``execute.closed_loop_kinds``), and
  ``closed_loop+<m>m<deg>deg`` in the same scenes shifted beyond the training jitter
  (``execute.robustness``): :func:`closed_loop_label`. The control ``closed_loop:other_command``
  (``execute.closed_loop_control``) commands the same scenes with another action's words and judges the
  motion as the pattern's own: the success of a motion that ignores the command, the floor to read the
  closed loop against.

The recorded joint states executed the same way give the ceiling of the check ("recorded").

Every command is first judged as ``pvae translate`` judges it: by the run's refusal rule (``pvae
understand``, pipeline/learn/understand.py) and by its scene. A refused command moves nothing and
counts as a failure (``refused`` says how many failures were refusals), never as a success.
"""

from __future__ import annotations

import multiprocessing as mp
import re
from collections.abc import Callable, Iterable, Iterator
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.config import Engine, Params, RandomiseConfig, SimulateConfig, positions_of
from pipeline.engines import declaring, run_tasks
from pipeline.interrupts import ignoring_ctrl_c
from pipeline.learn.data import DataError, EpisodeSet, Normaliser
from pipeline.schema import RANDOMISATION_FACTS
from pipeline.sim.randomise import Randomisation

FIRST_FRAME = "first_frame"  # the label of the first-frame protocol beside the description kinds
CLOSED_LOOP = "closed_loop"  # and of the closed loop
OTHER_COMMAND = "other_command"  # the closed loop's control: another action's command, judged as the pattern's own
OTHER_SEED = 41  # the namespace of the other commands' draws


@dataclass(frozen=True)
class Outcome:
    """The check of one executed trajectory."""

    passed: bool
    target_displacement: float  # along the commanded direction (m)
    other_displacement: float  # of the other object (m)
    refused: str | None = None  # why the run refused the command (then nothing moved)


@dataclass(frozen=True)
class Refusal:
    """A command the run refused (its rule, ``pvae understand``): nothing moves, and it is no success."""

    reason: str


@dataclass(frozen=True)
class DriveTask:
    """One closed-loop episode: a trained run carries out ``text`` in a fresh scene of a test pattern."""

    weights: str  # the run's model
    cae: str  # the CAE whose features it reads
    lengths: dict[int, int]  # speed word -> steps, from the run's training episodes
    text: str
    seed: int  # the scene's (a fresh one: pipeline.learn.closed_loop.scene_seed)
    options: dict  # the environment's reset options: the arrangement and the action the check judges
    objects: tuple[str, str, str]  # how the dataset names and draws its objects: named_by, shape, colour
    shift: tuple[float, float] = (0.0, 0.0)  # every object moved (m) and turned (degrees) beyond the jitter
    randomise: RandomiseConfig | None = None  # the dataset's domain randomisation, drawn for the fresh scene


def closed_loop_label(kind: str = "standard", shift: tuple[float, float] = (0.0, 0.0)) -> str:
    """The label of closed-loop outcomes: the description kind, and the scenes' shift where there is one."""
    label = CLOSED_LOOP if kind == "standard" else f"{CLOSED_LOOP}:{kind}"
    return f"{label}+{shift[0]:g}m{shift[1]:g}deg" if any(shift) else label


def parse_closed_loop_label(label: str) -> tuple[str, tuple[float, float]] | None:
    """``(kind, shift)`` of a :func:`closed_loop_label`; None for the labels of the other protocols."""
    found = re.fullmatch(rf"{CLOSED_LOOP}(?::(\w+))?(?:\+([\d.e-]+)m([\d.e-]+)deg)?", label)
    if not found:
        return None
    kind, metres, degrees = found.groups()
    return kind or "standard", (float(metres or 0), float(degrees or 0))


def scene_task(meta: dict, joints: np.ndarray) -> tuple:
    """What a simulator process needs to execute ``joints`` (T, 5) in the scene of episode ``meta``."""
    if meta.get("seed") is None or meta.get("left_shape") is None:
        raise DataError(f"episode {meta.get('episode_index')}: no recorded scene (seed and object shapes); "
                        "only simulated datasets can be executed, not an imported corpus")
    sides = positions_of(meta["arrangement"])
    objects = tuple((meta[f"{s}_object"], meta[f"{s}_shape"], meta[f"{s}_colour"]) for s in sides)
    return (objects, (meta["verb"], meta["side"], meta["speed"]), int(meta["seed"]), np.asarray(joints, np.float64),
            Randomisation.from_facts(meta, len(sides)))  # the recording's drawn light, table, camera and objects


def execute_all(tasks: Iterable[tuple], config: SimulateConfig, workers: int = 1,
                on_done: Callable[[], None] | None = None, engine: Engine = "local",
                address: str | None = None) -> list[Outcome]:
    """Execute every task (from :func:`scene_task`), in order; ``workers`` simulator processes, or Ray
    tasks (``engine``, ``address``: ``pipeline.engines``). A :class:`Refusal` moves nothing: its outcome is
    refused, not passed."""
    tasks = list(tasks)
    runnable = [t for t in tasks if not isinstance(t, Refusal)]
    runs = _run(runnable, config, workers) if engine == "local" else _run_on(engine, address, runnable, config,
                                                                              workers)
    results = []
    with closing(runs):  # the pool ends with the last outcome
        for task in tasks:
            results.append(Outcome(False, 0.0, 0.0, task.reason) if isinstance(task, Refusal) else next(runs))
            if on_done:
                on_done()
    return results


def _run(tasks: list[tuple], config: SimulateConfig, workers: int) -> Iterator[Outcome]:
    if workers <= 1 or len(tasks) < 2:
        _init(config)
        yield from map(_execute, tasks)
        return
    with ignoring_ctrl_c():
        pool = mp.get_context("spawn").Pool(workers, *declaring(_init, (config,)))
    with pool:
        yield from pool.imap(_execute, tasks, chunksize=8)


def _run_on(engine: Engine, address: str | None, tasks: list[tuple], config: SimulateConfig,
            workers: int) -> Iterator[Outcome]:
    """The outcomes in the tasks' order, from an engine that returns them as they finish."""
    done = dict(run_tasks(_execute_numbered, list(enumerate(tasks)), engine=engine, workers=workers, address=address,
                          init=_init, initargs=(config,), describe=lambda task: f"trajectory {task[0]}"))
    yield from (done[i] for i in range(len(tasks)))


def _execute_numbered(number: int, task: tuple) -> tuple[int, Outcome]:
    return number, _execute(task)


_recorder = None
_config: SimulateConfig | None = None
_features: dict[str, object] = {}  # CAE weights -> how it sees a frame (few: one per dataset and kind)
_driver: dict[str, object] = {}  # the run being driven alone: the tasks come run by run
_envs: dict[tuple, object] = {}  # one environment per way of drawing objects (and of shifting them)


def _init(config: SimulateConfig) -> None:
    global _recorder, _config
    from pipeline.sim.recorder import EpisodeRecorder

    if _recorder is None:
        _recorder, _config = EpisodeRecorder(config), config


def _execute(task: tuple | DriveTask) -> Outcome:
    if isinstance(task, DriveTask):
        return _drive(task)
    return _replay(_recorder, task, render=False)[1]


def _drive(task: DriveTask) -> Outcome:
    from pipeline import kernels
    from pipeline.learn.closed_loop import Driver, cae_features, drive
    from pipeline.sim.env import TabletopEnv
    from pipeline.threads import set_threads

    if task.weights not in _driver:
        set_threads(1)  # one simulator process a core, as the replays
        kernels.install_products()  # portable numerics: the products in an order fixed by their shapes
        if task.cae not in _features:
            _features[task.cae] = cae_features(task.cae)
        _driver.clear()
        _driver[task.weights] = Driver.load(task.weights, _features[task.cae], task.lengths)
    count = len(positions_of(task.options["arrangement"]))
    way = (task.objects, task.shift, task.randomise and task.randomise.model_dump_json(), count)
    if way not in _envs:
        named_by, shape, colour = task.objects
        _envs[way] = TabletopEnv(_config, named_by=named_by, shape=shape, colour=colour, shift_m=task.shift[0],
                                 yaw_shift_deg=task.shift[1], render_mode=None, randomise=task.randomise,
                                 objects_per_scene=count)
    driven = drive(_driver[task.weights], _envs[way], task.text, task.seed, task.options)
    return Outcome(driven.passed, driven.target_displacement, driven.other_displacement)


def _replay(recorder, task: tuple, render: bool) -> tuple[dict[str, np.ndarray], Outcome]:
    from pipeline.schema import ActionSpec
    from pipeline.sim.objects import ObjectSpec
    from pipeline.sim.scene import Arrangement

    objects, action, seed, joints, randomisation = task
    arrangement = Arrangement(*(ObjectSpec(*o) for o in objects))
    frames, check = recorder.replay(arrangement, ActionSpec(*action), seed, joints, render=render,
                                    randomisation=randomisation)
    return frames, Outcome(check.passed, round(check.target_displacement, 6), round(check.other_displacement, 6))


def execute_one(config: SimulateConfig, meta: dict, joints: np.ndarray, render: bool = False
                ) -> tuple[dict[str, np.ndarray], Outcome]:
    """Execute ``joints`` (T, 5) in the scene of episode ``meta``, judged as that episode's action;
    with ``render``, the camera frames come back too."""
    from pipeline.sim.recorder import EpisodeRecorder

    with EpisodeRecorder(config) as recorder:
        return _replay(recorder, scene_task(meta, joints), render)


def generated_joints(scaled: np.ndarray, lengths: np.ndarray, normaliser: Normaliser) -> list[np.ndarray]:
    """Decoder outputs (N, T, J) in [-1, 1] -> each trajectory in radians, cut to its length (``lengths``: the
    recorded ones, or the ones the model decoded)."""
    joints = normaliser.joints_back(scaled)
    return [joints[i, :length] for i, length in enumerate(lengths)]


def recorded_joints(episodes: EpisodeSet) -> list[np.ndarray]:
    """The recorded joint states of each episode (the ceiling: the motion that was demonstrated)."""
    return [episodes.joints[i, :length] for i, length in enumerate(episodes.lengths)]


def tally(outcomes: list[Outcome]) -> dict:
    """Success rate and counts of a list of outcomes (a refused command is one that failed: ``false`` counts it,
    ``refused`` says how many of those were refusals); the mean displacement of the motions made."""
    passed = np.array([o.passed for o in outcomes], bool)
    moved = [o.target_displacement for o in outcomes if o.refused is None]
    return {"success": float(passed.mean()) if len(passed) else 0.0, "true": int(passed.sum()),
            "false": int((~passed).sum()), "refused": sum(o.refused is not None for o in outcomes),
            "target_displacement_mean": round(float(np.mean(moved or [0])), 6)}


@dataclass
class ExecutionPlan:
    """Every trajectory to execute, and which (method, fold, kind) or recorded item each one is."""

    tasks: list[tuple | DriveTask | Refusal]
    labels: list[tuple[str, int, str]]  # (method, fold, kind); method "" = the recorded motion
    recorded: list[int]  # episode indices of the test items

    def add(self, task: tuple | DriveTask, label: tuple[str, int, str], refused: str | None = None) -> None:
        """One trajectory to execute, or the :class:`Refusal` of its command."""
        self.tasks.append(Refusal(refused) if refused else task)
        self.labels.append(label)


def execution_plan(params: Params, experiment: str, episodes: EpisodeSet, models: Path,
                   cae_weights: Callable[[str, str], Path] | None = None,
                   understanding: Path | None = None) -> ExecutionPlan:
    """Generate every trained run's test trajectories (each readable description kind) and the recorded ones;
    with ``cae_weights`` ((dataset, feature kind) -> the CAE), the closed-loop episodes of each run too. Each
    command is first judged by the run's refusal rule (from ``understanding``, ``pvae understand``'s record, else
    chosen now) and its scene: a refused one is a :class:`Refusal`, executed as nothing."""
    from pipeline.learn.checkpoint import load_member, normaliser_of
    from pipeline.learn.evaluate import description_kinds, episode_descriptions, speed_lengths, translate
    from pipeline.learn.runs import plan_runs
    from pipeline.learn.understand import Judge

    plan = ExecutionPlan([], [], [])
    seen: set[int] = set()
    for run in plan_runs(params, experiment, episodes):
        model, sidecar = load_member(run.weights_path(models))
        judge = Judge.of(model, sidecar["vocabulary"], run, episodes, understanding)
        normaliser = normaliser_of(sidecar)
        test = episodes.subset(np.array(sidecar["test_episodes"], np.int64))
        scenes = [m["arrangement"] for m in test.meta]
        lengths = speed_lengths(episodes.subset(np.array(sidecar["train_episodes"], np.int64)))
        for kind in description_kinds(model):
            texts = episode_descriptions(test, kind)
            refused = [v.refused for v in judge.verdicts(texts, scenes)]
            scaled = translate(model, test, normaliser, sidecar["features"], texts, lengths)
            trajectories = {kind: generated_joints(scaled.joints_from_language, test.lengths, normaliser)}
            if kind == "standard":
                trajectories[FIRST_FRAME] = generated_joints(scaled.joints_first_frame, scaled.lengths_first_frame,
                                                             normaliser)
            for label, generated in trajectories.items():
                for meta, joints, why in zip(test.meta, generated, refused, strict=True):
                    plan.add(scene_task(meta, joints), (run.method, run.fold, label), why)
        if cae_weights is not None and params.execute.closed_loop_per_action:
            _add_drives(plan, params, experiment, run, test, lengths, judge, cae_weights(sidecar["dataset"],
                                                                                         sidecar["features"]),
                        description_kinds(model), models)
        for meta, joints in zip(test.meta, recorded_joints(test), strict=True):
            if meta["episode_index"] not in seen:  # each test episode once, whichever run holds it out
                seen.add(meta["episode_index"])
                plan.add(scene_task(meta, joints), ("", -1, "recorded"))
                plan.recorded.append(int(meta["episode_index"]))
    return plan


def _add_drives(plan: ExecutionPlan, params: Params, experiment: str, run, test: EpisodeSet, lengths: dict[int, int],
                judge, cae: Path, readable: list[str], models: Path) -> None:
    """The run's closed-loop episodes: each kind it reads (or the standard alone), the control, the shifts."""
    if not cae.exists():
        raise DataError(f"{cae}: missing; the closed loop sees the live camera through the CAE of the run's "
                        f"features ({cae.stem}): run `pvae cae train`, or set execute.closed_loop_per_action: 0")
    kinds = readable if params.execute.closed_loop_kinds == "every" else ["standard"]
    shifts = [(s.position_m, s.yaw_deg) for s in params.execute.robustness.shifts
              if experiment in params.execute.robustness.experiments]
    control = [OTHER_COMMAND] if params.execute.closed_loop_control else []
    drives = [(kind, (0.0, 0.0)) for kind in kinds + control] + [("standard", s) for s in shifts if any(s)]
    randomise = _scene_randomise(params, experiment, test)
    for kind, shift in drives:
        tasks = drive_tasks(test, run.weights_path(models), cae, lengths, params.execute.closed_loop_per_action,
                            kind, shift, randomise)
        verdicts = judge.verdicts([t.text for t in tasks], [t.options["arrangement"] for t in tasks])
        for task, verdict in zip(tasks, verdicts, strict=True):
            plan.add(task, (run.method, run.fold, closed_loop_label(kind, shift)), verdict.refused)


def _scene_randomise(params: Params, experiment: str, episodes: EpisodeSet) -> RandomiseConfig | None:
    """How the closed loop's fresh scenes are randomised: as the params define the experiment's dataset, which must
    agree with how its episodes were recorded (with a randomisation, or without)."""
    name = params.experiment(experiment).dataset
    defined = params.datasets.get(name)
    randomise = defined.randomise if defined else None
    recorded = any(meta.get(key) is not None for meta in episodes.meta for key in RANDOMISATION_FACTS)
    if recorded != (randomise is not None):
        raise DataError(f"datasets.{name}.randomise: {'set' if randomise else 'not set'} in the params, but the "
                        f"dataset's episodes were recorded {'without' if randomise else 'with'} randomisation; the "
                        "closed loop draws its fresh scenes by the params: make them agree")
    return randomise


def drive_tasks(test: EpisodeSet, weights: Path, cae: Path, lengths: dict[int, int], per_action: int,
                kind: str = "standard", shift: tuple[float, float] = (0.0, 0.0),
                randomise: RandomiseConfig | None = None) -> list[DriveTask]:
    """The closed-loop episodes of one run: the first ``per_action`` test patterns of each action (by episode
    index), each commanded by its description of ``kind`` in a fresh scene (the same scenes for every kind and
    run; ``shift``: moved and turned beyond the training jitter; ``randomise``: the dataset's randomisation)."""
    from pipeline.learn.closed_loop import scene_seed
    from pipeline.learn.evaluate import episode_descriptions

    texts = other_commands(test) if kind == OTHER_COMMAND else episode_descriptions(test, kind)
    taken, tasks = {}, []
    for row in np.argsort(test.episode_index, kind="stable"):
        meta = test.meta[row]
        patterns = taken.setdefault(meta["action"], set())
        if int(test.pattern_index[row]) in patterns or len(patterns) >= per_action:
            continue
        patterns.add(int(test.pattern_index[row]))
        named_by = "colour" if meta["left_object"] == meta["left_colour"] else "shape"
        tasks.append(DriveTask(str(weights), str(cae), lengths, texts[row], scene_seed(int(test.episode_index[row])),
                               {"arrangement": meta["arrangement"], "action": meta["action"]},
                               (named_by, meta["left_shape"], meta["left_colour"]), shift, randomise))
    return tasks


def other_commands(episodes: EpisodeSet) -> list[str]:
    """For each episode, the standard command of another action in its scene: the same speed, another verb or the
    other object (drawn per episode index, among the episodes' verbs). Judged as the episode's own action, a
    motion that follows it fails; one that ignores the command passes as often as with the right words."""
    from pipeline import registry
    from pipeline.language import description
    from pipeline.schema import all_actions

    present = {m["verb"] for m in episodes.meta}
    verbs = tuple(v for v in registry.VERB_SPECS if v in present)
    out = []
    for index, meta in zip(episodes.episode_index, episodes.meta, strict=True):
        others = [a for a in all_actions(verbs=verbs, sides=positions_of(meta["arrangement"]), speeds=(meta["speed"],))
                  if (a.verb, a.side) != (meta["verb"], meta["side"])]
        other = others[int(np.random.default_rng([OTHER_SEED, int(index)]).integers(len(others)))]
        out.append(description(other.verb, meta[f"{other.side}_object"], other.speed))
    return out


def execution_headline(result: dict) -> dict:
    """The executed-motion results as DVC metrics: per method and description kind, the mean and std of
    success over folds, and the recorded motion's success (the ceiling)."""
    methods = {method: {kind: {"mean": round(v["success_mean"], 6), "std": round(v["success_std"], 6)}
                        for kind, v in entry["summary"].items()} for method, entry in result["methods"].items()}
    return {"recorded_success": round(result["recorded"]["success"], 6), **methods}


def summarise_execution(experiment: str, plan: ExecutionPlan, outcomes: list[Outcome]) -> dict:
    """Success per method, fold and kind; mean and std over folds; the recorded motion's ceiling."""
    groups: dict[tuple[str, int, str], list[Outcome]] = {}
    for label, outcome in zip(plan.labels, outcomes, strict=True):
        groups.setdefault(label, []).append(outcome)
    result: dict = {"experiment": experiment, "recorded": tally(groups.pop(("", -1, "recorded"), [])), "methods": {}}
    for (method, fold, kind), items in groups.items():
        entry = result["methods"].setdefault(method, {"folds": {}, "summary": {}})
        entry["folds"].setdefault(f"fold-{fold}", {})[kind] = tally(items)
    for entry in result["methods"].values():
        kinds = list(next(iter(entry["folds"].values())))
        for kind in kinds:
            rates = np.array([f[kind]["success"] for f in entry["folds"].values()])
            entry["summary"][kind] = {"success_mean": float(rates.mean()), "success_std": float(rates.std()),
                                      **{n: sum(f[kind][n] for f in entry["folds"].values())
                                         for n in ("true", "false", "refused")}}
    return result
