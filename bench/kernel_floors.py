"""Variants of pipeline/nets/fused_cell.cpp for ``bench/train.py --kernel-floors``: the kernel with a part of
its work removed, to measure how much of a training step that part takes. They live here, not in the kernel
built for users: each variant is the production source with named functions' bodies replaced."""

from __future__ import annotations

import tempfile
from pathlib import Path

from pipeline.nets.fused import SOURCE

NO_CELL_MATHS = {  # the same stores as the cell's maths, with no maths and no loads
    "forward_row": """
#pragma omp simd
  for (int64_t k = 0; k < H; ++k) { a[k] = a[H + k] = a[2 * H + k] = a[3 * H + k] = 0.5f; t[k] = c[k] = h[k] = 0.1f; }
""",
    "backward_row": """
#pragma omp simd
  for (int64_t k = 0; k < H; ++k) dg[k] = dg[H + k] = dg[2 * H + k] = dg[3 * H + k] = dco[k] = 0.01f;
  for (int64_t q = 0; q < kPartial; ++q)
#pragma omp simd
    for (int64_t k = 0; k < H; ++k) dp[q * H + k] += 0.01f;
  if (dho != nullptr) for (int64_t k = 0; k < H; ++k) dho[k] = 0.f;
""",
}
NO_STEP_PRODUCTS = {  # every per-step product as if A B were zero (the weight gradients' included)
    "product": """
  if (!add) for (int64_t r = 0; r < m; ++r) std::fill_n(C + r * ldc, N, 0.f);
""",
}
FLOORS = {"cell maths removed": NO_CELL_MATHS, "per-step products removed": NO_STEP_PRODUCTS,
          "both removed": {**NO_CELL_MATHS, **NO_STEP_PRODUCTS}}


def with_bodies(source: str, bodies: dict[str, str]) -> str:
    """``source`` with the body of each ``inline void NAME(...)`` replaced by ``bodies[NAME]``."""
    for name, body in bodies.items():
        start = source.index(f"inline void {name}(")
        opening = source.index("{", start)
        depth, end = 0, opening
        for end in range(opening, len(source)):
            depth += {"{": 1, "}": -1}.get(source[end], 0)
            if depth == 0:
                break
        source = source[:opening + 1] + body + source[end:]
    return source


def variant(label: str, folder: Path | None = None) -> Path:
    """The source file of floor ``label`` (a key of FLOORS), written to ``folder`` (a new temporary one)."""
    folder = folder or Path(tempfile.mkdtemp(prefix="pvae-floors-"))
    path = folder / f"fused_cell_{label.replace(' ', '_').replace('-', '_')}.cpp"
    path.write_text(with_bodies(SOURCE.read_text(), FLOORS[label]))
    return path
