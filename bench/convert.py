"""Benchmark of the convert stage; prints ratios measured side by side in one run.

1. conversion throughput (frames/s, MB/s of MCAP input) vs a plain read of the same MCAP files
   (``read_episode`` of every episode: the I/O and decoding floor), both with the same number of
   processes                                                              target >= 0.50
2. peak memory (max RSS of the converter and of its largest worker) converting 1x and 4x as many
   episodes                                                               target: no growth

Uses data/raw/colours when it exists (216 vs 864 episodes); otherwise simulates 48 episodes first
(12 vs 48). Usage: python bench/convert.py [--raw DIR] [--workers 2] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_CHILD = """
import json, resource, sys, time
from pipeline.config import ConvertConfig
from pipeline.formats.convert import convert_dataset
import datasets  # imported before the clock starts, as the plain read has its imports loaded too
raw, out, workers, limit = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
start = time.perf_counter()
summary = convert_dataset(raw, out, ConvertConfig(), workers=workers, limit=limit)
seconds = time.perf_counter() - start
print(json.dumps({"seconds": seconds, "frames": summary.frames, "bytes": summary.source_bytes,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "child_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))
"""


def _read_one(path: str) -> int:
    from pipeline.formats.mcap_episode import read_episode

    return read_episode(path).num_frames


def plain_read(paths: list[Path], workers: int) -> tuple[float, int]:
    start = time.perf_counter()
    if workers <= 1:
        frames = sum(_read_one(str(p)) for p in paths)
    else:
        with ProcessPoolExecutor(workers) as pool:
            frames = sum(pool.map(_read_one, [str(p) for p in paths], chunksize=4))
    return time.perf_counter() - start, frames


def convert_in_child(raw: Path, workers: int, limit: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        result = subprocess.run([sys.executable, "-c", _CHILD, str(raw), str(Path(tmp) / "out"), str(workers), str(limit)],
                                capture_output=True, text=True, check=True, cwd=REPO)
    return json.loads(result.stdout.strip().splitlines()[-1])


def ensure_raw(raw: Path | None, tmp: Path) -> tuple[Path, int]:
    if raw is None and (REPO / "data/raw/colours/manifest.json").exists():
        return REPO / "data/raw/colours", 216
    if raw is not None:
        return raw, len(json.loads((raw / "manifest.json").read_text())["episodes"]) // 4
    from pipeline.config import SimulateConfig, load_params
    from pipeline.sim.dataset import simulate_dataset

    small = load_params(REPO / "params.yaml").dataset("colours").model_copy(
        update={"arrangements": ["red+blue", "green+red"], "repetitions": 2})
    simulate_dataset("bench", small, SimulateConfig(), tmp / "raw", workers=2)
    return tmp / "raw", 12


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--raw", type=Path, help="raw dataset folder (default data/raw/colours)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=3, help="interleaved repetitions; the fastest of each counts")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        raw, base = ensure_raw(args.raw, Path(tmp))
        manifest = json.loads((raw / "manifest.json").read_text())
        paths = [raw / e["file"] for e in manifest["episodes"][:base]]
        mb = sum(p.stat().st_size for p in paths) / 1e6
        for workers in sorted({1, args.workers}):
            read_s, conv = float("inf"), None
            for _ in range(args.rounds):  # interleaved; the fastest of each (the machine is shared and noisy)
                seconds, frames = plain_read(paths, workers)
                read_s = min(read_s, seconds)
                run = convert_in_child(raw, workers, base)
                conv = run if conv is None or run["seconds"] < conv["seconds"] else conv
            print(f"{workers} process(es), {base} episodes, {frames} frames, {mb:.0f} MB of MCAP")
            print(f"  plain read     : {frames / read_s:8.0f} frames/s {mb / read_s:7.1f} MB/s")
            print(f"  convert        : {conv['frames'] / conv['seconds']:8.0f} frames/s {mb / conv['seconds']:7.1f} MB/s")
            print(f"  convert / read : {read_s / conv['seconds']:8.2f}   (target >= 0.50)")
        big = convert_in_child(raw, args.workers, 4 * base)
        small = convert_in_child(raw, args.workers, base)
        print(f"peak memory, {args.workers} workers: converter {small['rss_mb']:.0f} MB at 1x ({base} episodes), "
              f"{big['rss_mb']:.0f} MB at 4x ({4 * base}); largest worker {small['child_rss_mb']:.0f} / "
              f"{big['child_rss_mb']:.0f} MB")
        print(f"memory 4x / 1x   : {big['rss_mb'] / small['rss_mb']:8.2f}   (target: about 1, no growth)")


if __name__ == "__main__":
    main()
