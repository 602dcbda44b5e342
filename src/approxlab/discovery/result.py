"""The result of a discovery run: the Pareto front of error against shader cost."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from ..errors import ApproxlabError
from ..models.expression import ExpressionModel, parametrize


@dataclass(frozen=True)
class FrontMember:
    """One formula of the front: its text (constants inlined), RMS error and op count."""

    formula: str
    error: float
    complexity: int

    def model(self, inputs: Sequence[str], *, name: str = "discovered") -> ExpressionModel:
        """The formula with its constants as parameters (start = the discovered values)."""
        return parametrize(self.formula, inputs, name=name)

    def glsl(self, inputs: Sequence[str], *, function: str = "discovered") -> str:
        model = self.model(inputs)
        return model.glsl(model.start, function=function)


def pareto_front(candidates: Iterable[FrontMember]) -> tuple[FrontMember, ...]:
    """The non-dominated members, by increasing complexity (so strictly decreasing error).

    A member is kept when no other has lower-or-equal complexity and strictly lower error; of equal
    (complexity, error) the first seen is kept, so the front is deterministic.
    """
    best: dict[int, FrontMember] = {}
    for c in candidates:
        if c.complexity not in best or c.error < best[c.complexity].error:
            best[c.complexity] = c
    front: list[FrontMember] = []
    for complexity in sorted(best):
        member = best[complexity]
        if not front or member.error < front[-1].error:
            front.append(member)
    return tuple(front)


@dataclass(frozen=True)
class DiscoveryResult:
    """Front plus what is needed to repeat and judge the run."""

    front: tuple[FrontMember, ...]
    inputs: tuple[str, ...]
    operators: tuple[str, ...]
    seed: int
    generations: int  # generations actually run
    population: int
    evaluations: int
    elapsed_s: float
    stopped_by: str  # "generations" or "time-budget"
    config: dict[str, Any] = field(default_factory=dict)

    def best(self, max_complexity: int | None = None) -> FrontMember:
        """The most accurate member with at most ``max_complexity`` operations."""
        allowed = [
            m for m in self.front if max_complexity is None or m.complexity <= max_complexity
        ]
        if not allowed:
            raise ApproxlabError(
                f"No front member has at most {max_complexity} operations; the cheapest has "
                f"{self.front[0].complexity}."
            )
        return min(allowed, key=lambda m: m.error)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["front"] = [asdict(m) for m in self.front]
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)
