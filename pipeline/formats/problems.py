"""The problems ``pvae validate`` finds in a dataset, one line each, up to a limit."""

from __future__ import annotations


class Problems(list):
    """Problems found so far; validation stops early once there are ``limit`` of them. ``where``: the file
    being checked, named if it cannot be checked at all."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.limit = limit
        self.where = "meta/episodes"

    def append(self, problem: str) -> None:
        """One line, however many the message of a library it quotes has (pyarrow's thrift errors have three)."""
        super().append(" ".join(problem.split()))

    def extend(self, problems) -> None:
        for problem in problems:
            self.append(problem)

    @property
    def full(self) -> bool:
        return len(self) >= self.limit

    def names(self, name: str) -> bool:
        """Whether a problem already names the file ``name``, or the folder it lies in (``meta/episodes: ...``)."""
        named = {p.split(":", 1)[0].rstrip("/") for p in self}
        return name in named or any(name.startswith(f"{n}/") for n in named)
