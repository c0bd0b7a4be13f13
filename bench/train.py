"""Benchmark of PVAE training; prints ratios measured side by side in one run.

1. seconds per training iteration (batch 100, a real mix of 100- and 50-step episodes) of
   - the reference's way: a plain per-time-step float32 PyTorch loop of the same model
     (``PlainPVAE`` below: nn.Linear gates, one model at a time, masks by multiplication),
   - ours, one model: eager cells, then the fused C++ cell (the batch sorted longest first, as
     the trainer batches it, so the recurrences stop computing the ended episodes),
   - ours, an ensemble of E models trained as one (folds x methods), per model,
   - the same with ``train.matmul_precision: bfloat16`` (bfloat16 inputs, float32 sums: AMX),
   for the LSTM language encoder and for the BERT (MiniLM) encoder, every row timed in turn with
   the plain loop over ``--rounds``, the fastest round counting.           target >= 5x (PVAE)
   With ``--kernel-floors``: the same ratio for builds of the kernels without the cells' maths (the
   same stores, no loads), without the per-step products (in float32 the weight gradients' too,
   summed inside the backward kernels), and without both, likewise interleaved
   with the plain loop: how much each part of the kernels costs, and what is left.
2. with ``--to-accuracy EXPERIMENT``: training wall time until one PVAE (the experiment's first
   PVAE method, or --method; fold 0, or the --fold list trained as one ensemble as the pipeline
   does; the params' schedule) reaches 100 % action→language on its training episodes, and until
   it reaches >= 99 % on its test episodes (target: <= 10 min on 6 colours); needs the converted
   dataset and features (``dvc repro``).

Usage: python bench/train.py [--steps 5] [--rounds 3] [--members 4 12] [--kernel-floors]
       [--to-accuracy exp2 --check-every 100]
"""

from __future__ import annotations

import argparse
import time
from contextlib import contextmanager

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from pipeline.config import load_params
from pipeline.nets import fused as fused_cells
from pipeline.nets.bert import BertLanguageEncoder
from pipeline.nets.fused import bfloat16_kernel, matmul_precision
from pipeline.nets.losses import binding_loss
from pipeline.nets.peephole import reverse_steps
from pipeline.nets.pvae import PairedAutoencoders, PVAEConfig, use_fused
from pipeline.threads import set_threads

B, T, V, VISION, JOINTS, H, Z = 100, 100, 23, 30, 5, 100, 50


class PlainCell(nn.Module):
    """A peephole LSTM cell written plainly: one nn.Linear over [x, h], separate gate operations."""

    def __init__(self, inputs: int, hidden: int = H) -> None:
        super().__init__()
        self.linear = nn.Linear(inputs + hidden, 4 * hidden)
        self.peep = nn.Parameter(torch.zeros(3, hidden))

    def forward(self, x, state):
        h, c = state
        i, j, f, o = self.linear(torch.cat([x, h], -1)).chunk(4, -1)
        i = torch.sigmoid(i + self.peep[0] * c)
        f = torch.sigmoid(f + self.peep[1] * c + 0.8)
        c = f * c + i * torch.tanh(j)
        o = torch.sigmoid(o + self.peep[2] * c)
        return o * torch.tanh(c), c


class PlainPVAE(nn.Module):
    """The same PVAE, time step by time step, the way the reference code runs it.

    ``reverse`` reads both encoders' input backwards (each row over its own valid steps) and
    ``all_layers`` takes the latent from every encoder layer's final (h, c): the reference's
    encoder, as ``model.reverse_input`` / ``model.encoder_state: all_layers``.
    """

    def __init__(self, bert: nn.Module | None = None, reverse: bool = False, all_layers: bool = False) -> None:
        super().__init__()
        self.bert, self.reverse, self.all_layers = bert, reverse, all_layers
        self.lang_enc = PlainCell(V)
        self.act_enc = nn.ModuleList([PlainCell(VISION + JOINTS), PlainCell(H)])
        widths = (2 * H, 2 * H, 4 * H, 4 * H) if all_layers else (H,) * 4  # language: 1 layer, action: 2
        self.heads = nn.ModuleList([nn.Linear(width, Z) for width in widths])
        self.lang_init, self.act_init = nn.Linear(Z, 2 * H), nn.Linear(Z, 4 * H)
        self.lang_dec, self.lang_out = PlainCell(V), nn.Linear(H, V)
        self.act_dec = nn.ModuleList([PlainCell(VISION + JOINTS), PlainCell(H)])
        self.act_out = nn.Linear(H, JOINTS)

    def loss(self, words, vision, joints, mask, bert_input=None):
        zero = vision.new_zeros(len(vision), H)
        if self.bert is not None:
            lm, ll = (t[0] for t in self.bert(bert_input))
        else:
            s = (zero, zero)
            for t in (reversed if self.reverse else iter)(range(words.shape[1])):
                s = self.lang_enc(words[:, t], s)
            read = torch.cat(s, -1) if self.all_layers else s[0]
            lm, ll = self.heads[0](read), self.heads[1](read)
        inputs = torch.cat([vision, joints], -1)
        if self.reverse:  # each row over its own valid steps, as the pipeline does
            inputs = reverse_steps(inputs[None], mask[None].long())[0]
        states = [(zero, zero), (zero, zero)]
        for t in range(vision.shape[1]):
            m = mask[:, t:t + 1]
            x = inputs[:, t]
            for k, cell in enumerate(self.act_enc):
                h, c = cell(x, states[k])
                states[k] = (m * h + (1 - m) * states[k][0], m * c + (1 - m) * states[k][1])
                x = states[k][0]
        read = torch.cat([v for state in states for v in state], -1) if self.all_layers else x
        am, al = self.heads[2](read), self.heads[3](read)
        zl = lm + torch.exp(ll / 2) * torch.randn_like(lm) * 0.1
        za = am + torch.exp(al / 2) * torch.randn_like(am) * 0.1
        h, c = self.lang_init(zl).chunk(2, -1)
        s, token, logits = (h, c), F.one_hot(torch.zeros(len(zl), dtype=torch.long), V).float(), []
        for _ in range(4):
            s = self.lang_dec(token, s)
            logits.append(self.lang_out(s[0]))
            token = F.one_hot(logits[-1].argmax(-1), V).float()
        parts = self.act_init(za).chunk(4, -1)
        states, j, outputs = [(parts[0], parts[1]), (parts[2], parts[3])], joints[:, 0], [joints[:, 0]]
        for t in range(vision.shape[1] - 1):
            x = torch.cat([vision[:, t], j], -1)
            for k, cell in enumerate(self.act_dec):
                states[k] = cell(x, states[k])
                x = states[k][0]
            j = torch.tanh(self.act_out(x))
            outputs.append(j)
        predicted = torch.stack(outputs, 1)
        language = F.cross_entropy(torch.stack(logits, 1).flatten(0, 1), words[:, 1:].argmax(-1).flatten())
        action = ((predicted - joints) ** 2 * mask[..., None]).sum() / (mask.sum() * JOINTS)
        kl = sum(0.5 * (m_.pow(2) + lv.exp() - 1 - lv).sum(-1).mean() for m_, lv in ((lm, ll), (am, al)))
        return language + action + 2 * binding_loss(lm, am) + kl


def batch(members: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    lengths = torch.where(torch.rand(members, B, generator=g) < 0.5, T, T // 2)
    mask = torch.arange(T).view(1, 1, T) < lengths.unsqueeze(-1)
    words = torch.randint(1, V, (members, B, 5), generator=g)
    words[..., 0] = words[..., -1] = 0
    vision = torch.randn(members, B, T, VISION, generator=g) * mask.unsqueeze(-1)
    joints = (torch.rand(members, B, T, JOINTS, generator=g) * 2 - 1) * mask.unsqueeze(-1)
    return words, vision, joints, mask


def longest_first(words, vision, joints, mask):
    """Each member's rows sorted longest first, as the trainer batches them (the recurrences then
    stop computing the episodes that have ended)."""
    order = torch.argsort(-mask.sum(-1), dim=1, stable=True)
    take = lambda t: torch.stack([t[e, order[e]] for e in range(len(order))])  # noqa: E731
    return take(words), take(vision), take(joints), take(mask)


def seconds_per_step(step, steps: int) -> float:
    """The fastest of ``steps`` timed steps after a warm-up: on a shared machine noise only adds time,
    so the minimum is the estimate that one busy moment does not move (each side of a ratio alike)."""
    step()  # warm-up
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    return min(times)


def plain_step(bert: nn.Module | None, bert_input, config: PVAEConfig):
    """One training step of the plain per-step loop (``PlainPVAE``) on the bench batch, as a function."""
    torch.manual_seed(0)
    model = PlainPVAE(bert, config.reverse_input, config.encoder_state == "all_layers")
    optimiser = torch.optim.Adam(model.parameters(), 1e-4)
    words, vision, joints, mask = batch(1)
    one_hot = F.one_hot(words[0], V).float()

    def step():
        optimiser.zero_grad()
        model.loss(one_hot, vision[0], joints[0], mask[0].float(), bert_input).backward()
        optimiser.step()
    return step


def ours_step(members: int, fused: bool, bert: nn.Module | None, bert_input, config: PVAEConfig, sort: bool = True,
              precision: str = "float32"):
    """One training step of our PVAE (an ensemble of ``members``) on the bench batch, as a function."""
    torch.manual_seed(0)
    model = PairedAutoencoders(config, [True] * members, bert)
    use_fused(model, fused)
    optimiser = torch.optim.Adam(model.parameters(), 1e-4, fused=True)  # as the trainer
    words, vision, joints, mask = longest_first(*batch(members)) if sort else batch(members)
    language = bert_input if bert is not None else words

    def step():
        optimiser.zero_grad()
        with matmul_precision(precision):
            model.losses(language, words, vision, joints, mask)["total"].sum().backward()
        optimiser.step()
    return step


def interleaved(steps: dict[str, tuple], repeats: int, rounds: int) -> dict[str, float]:
    """Seconds per iteration per model of each ``label: (step function, models)``, timed in turn over
    ``rounds`` (each the fastest of ``repeats`` steps), the fastest round counting: a busy or slow spell
    of the shared machine then falls on every row of a round alike, not on one side of a ratio."""
    best = {label: float("inf") for label in steps}
    for _ in range(rounds):
        for label, (step, models) in steps.items():
            best[label] = min(best[label], seconds_per_step(step, repeats) / models)
    return best


def encoder_config(params_path: str) -> PVAEConfig:
    """The params' model settings (sizes, reading direction, latent source) at the study's data sizes."""
    return PVAEConfig(**load_params(params_path).model.model_dump())


def speed(args) -> None:
    config = encoder_config(args.params)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; batch {B}, episodes of {T} and {T // 2} "
          f"steps; encoders {'backwards' if config.reverse_input else 'forwards'}, latent from "
          f"{config.encoder_state} ({args.params}); seconds per iteration per model, the fastest of {args.steps} "
          f"steps in the fastest of {args.rounds} interleaved rounds; bfloat16 products on "
          f"{'oneDNN (AMX)' if bfloat16_kernel() else 'float32 emulation (no bfloat16 kernel here)'}")
    for encoder in ("lstm", "bert"):
        bert = BertLanguageEncoder() if encoder == "bert" else None
        bert_input = bert.tokenize(["push red slowly", "move-up scarlet unhurriedly"] * (B // 2)) if bert else None
        rows = [("ours, eager cells", 1, False, True, "float32"), ("ours, fused cell", 1, True, True, "float32")]
        if bert is None:
            rows += [(f"ours, fused, ensemble of {m}", m, True, True, "float32") for m in args.members]
            rows.append((f"ours, fused, ensemble of {args.members[-1]}, batch not sorted", args.members[-1], True,
                         False, "float32"))
        sizes = [1, *args.members] if bert is None else [1]
        rows += [(f"ours, fused, bfloat16 products, {_models(m)}", m, True, True, "bfloat16") for m in sizes]
        steps = {"plain": (plain_step(bert, bert_input, config), 1)}
        steps |= {label: (ours_step(members, fused, bert, bert_input, config, sort, precision), members)
                  for label, members, fused, sort, precision in rows}
        best = interleaved(steps, args.steps, args.rounds)
        plain = best.pop("plain")
        print(f"[{encoder}] plain per-step loop (reference's way): {plain:.3f} s")
        for label, ours in best.items():
            print(f"[{encoder}] {label}: {ours:.3f} s  -> {plain / ours:.2f}x the plain loop", flush=True)


@contextmanager
def kernels(module):
    """Run the fused autograd Functions on another build of fused_cell.cpp (they call fused_cells.extension())."""
    before = fused_cells.extension
    fused_cells.extension = lambda: module
    try:
        yield
    finally:
        fused_cells.extension = before


def kernel_floors(args) -> None:
    """The ratio to the plain loop of the fused step as built and of builds of its kernels without the cells'
    maths (the same stores, no loads), without the per-step products (the weight gradients' included), or without
    both: how much of a step each part takes, and what is left (stores, the language side, the rest)."""
    config = encoder_config(args.params)
    from kernel_floors import FLOORS, variant  # bench/kernel_floors.py: the variants of the kernel source

    builds = {"as built": fused_cells.extension()}
    for label in FLOORS:
        source = variant(label)
        builds[label] = fused_cells.build("pvae_" + source.stem, source)
    print(f"kernel floors: the fastest of {args.steps} steps in the fastest of {args.rounds} interleaved rounds, "
          "s / iteration / model (LSTM encoder, float32)")
    for members in [1, *args.members]:
        steps = {"plain": (plain_step(None, None, config), 1)}
        for label, module in builds.items():
            with kernels(module):
                steps[label] = (_on(module, ours_step(members, True, None, None, config)), members)
        best = interleaved(steps, args.steps, args.rounds)
        plain = best.pop("plain")
        print(f"[{_models(members)}] plain loop {plain:.3f} s", flush=True)
        for label, seconds in best.items():
            print(f"[{_models(members)}]   fused, {label}: {seconds:.3f} s -> {plain / seconds:.2f}x", flush=True)


def _on(module, step):
    """``step`` run on the kernel build ``module``."""
    def run():
        with kernels(module):
            step()
    return run


def _models(members: int) -> str:
    return "one model" if members == 1 else f"ensemble of {members}"


def to_accuracy(args) -> None:
    """Train one PVAE method (its folds as one ensemble) with the params' schedule, checking accuracy every
    ``check_every`` steps, until every fold reaches >= 99 % test."""
    from pipeline.learn.runs import load_experiment_data, plan_runs
    from pipeline.learn.train import EnsembleTrainer, pick_device

    params = load_params(args.params)
    episodes = load_experiment_data(params, args.to_accuracy)
    method = args.method or next(m for m in params.experiment(args.to_accuracy).methods
                                 if params.methods[m].model == "pvae")
    runs = plan_runs(params, args.to_accuracy, episodes, [method], args.fold)
    trainer = EnsembleTrainer(runs, episodes, params, pick_device(params.train.device))
    start, seconds, reached = time.perf_counter(), 0.0, {}
    for step in range(runs[0].iterations):
        trainer.step(step)
        if (step + 1) % args.check_every and step + 1 != runs[0].iterations:
            continue
        seconds = time.perf_counter() - start
        results = [_accuracy(trainer, member, run, episodes) for member, run in enumerate(runs)]
        start += time.perf_counter() - start - seconds  # evaluation time does not count
        for run, result in zip(runs, results, strict=True):
            print(f"step {step + 1}, fold {run.fold}: {seconds:.0f} s training, action→language train "
                  f"{100 * result['train']:.2f} %, test {100 * result['test']:.2f} %; language→language train "
                  f"{100 * result['train language']:.2f} %, test {100 * result['test language']:.2f} %", flush=True)
        test = float(np.mean([r["test"] for r in results]))
        if len(runs) > 1:
            print(f"step {step + 1}, mean of {len(runs)} folds: action→language train "
                  f"{100 * np.mean([r['train'] for r in results]):.2f} %, test {100 * test:.2f} %", flush=True)
        if all(r["train"] == 1.0 for r in results) and "train" not in reached:
            reached["train"] = (step + 1, seconds, test)
        if all(r["test"] >= 0.99 for r in results) and "test" not in reached:
            reached["test"] = (step + 1, seconds, test)
            if not args.whole_schedule:
                break
    for side, target in (("train", "100 % on the training set"), ("test", ">= 99 % on the test set")):
        if side in reached:
            steps, at, test = reached[side]
            print(f"{target} after {steps} steps, {at / 60:.1f} min (test then {100 * test:.2f} %)")
        else:
            print(f"{target}: not reached in {runs[0].iterations} steps ({seconds / 60:.1f} min)")


def _accuracy(trainer, member: int, run, episodes) -> dict[str, float]:
    """Action→language and language→language accuracy of one ensemble member on its train and test side."""
    from pipeline.learn.checkpoint import build_model, member_state
    from pipeline.learn.evaluate import evaluate_side, translate

    model = build_model(trainer.configs[member], [run.variational], trainer.bert)
    model.load_state_dict(member_state(trainer.model, member))
    model.eval()
    result = {}
    for side, rows in (("train", run.split.train), ("test", run.split.test)):
        subset = episodes.subset(rows)
        numbers = evaluate_side(translate(model, subset, run.normaliser, run.config.features), subset, run.normaliser)
        result[side] = numbers["action_to_language"]["accuracy"]
        result[f"{side} language"] = numbers["language_to_language"]["accuracy"]
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5, help="timed steps per row (the fastest counts)")
    parser.add_argument("--members", type=int, nargs="*", default=[4, 12])
    parser.add_argument("--to-accuracy", metavar="EXPERIMENT")
    parser.add_argument("--method", help="the experiment's method to train (default: its first PVAE)")
    parser.add_argument("--fold", type=int, nargs="+", default=[0],
                        help="the folds to train with --to-accuracy, as one ensemble")
    parser.add_argument("--check-every", type=int, default=100)
    parser.add_argument("--params", default="params.yaml")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--kernel-floors", action="store_true",
                        help="also time builds of the kernels without their cell maths and/or per-step products")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the rows (and of --kernel-floors)")
    parser.add_argument("--whole-schedule", action="store_true", help="train on to the end after reaching 99 %%")
    args = parser.parse_args()
    set_threads(load_params(args.params).train.threads)  # as the pipeline's stages: runs repeat bit for bit
    if not args.skip_speed:
        speed(args)
    if args.kernel_floors:
        kernel_floors(args)
    if args.to_accuracy:
        to_accuracy(args)


if __name__ == "__main__":
    main()
