"""Reproduce Table 4 of the paper from Table 3's ellipses (``conic-planner reproduce``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from . import paper
from .ellipse import Ellipse
from .planner import Planner, PlanResult

__all__ = ["ExampleComparison", "detected_scene_ellipses", "format_table", "reproduce_table4"]


@dataclass(frozen=True)
class ExampleComparison:
    """One example of Table 4: the paper's published numbers next to ours."""

    example: paper.PaperExample
    result: PlanResult

    @property
    def selection_matches(self) -> bool:
        return self.result.best_index == self.example.selected

    @property
    def cost_errors(self) -> list[float]:
        """``|J − J_paper|`` per cone (inf where our cone has no plan)."""
        return [
            abs(c.cost - j) if c.found else float("inf")
            for c, j in zip(self.result.cones, self.example.costs, strict=True)
        ]

    @property
    def position_errors(self) -> list[float]:
        """``‖X − X_paper‖`` per cone [m] (inf where our cone has no plan)."""
        return [
            float(np.linalg.norm(c.position - np.asarray(x))) if c.found else float("inf")
            for c, x in zip(self.result.cones, self.example.positions, strict=True)
        ]


def reproduce_table4(
    ellipses_for: Callable[[paper.PaperExample], Sequence[Ellipse]] | None = None,
) -> list[ExampleComparison]:
    """Plan every example of Table 4.

    Args:
        ellipses_for: Returns the ellipses to plan with for an example; by default
            Table 3's (``example.ellipses``). ``--from-images`` passes detected ones.
    """
    out = []
    for ex in paper.EXAMPLES:
        ellipses = ex.ellipses if ellipses_for is None else ellipses_for(ex)
        planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
        result = planner.plan(ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt)
        out.append(ExampleComparison(ex, result))
    return out


def detected_scene_ellipses(scene: str, **detect_options) -> tuple[Ellipse, ...]:
    """Render a paper scene (256²), detect its ellipses and order them as Table 3.

    Each detected ellipse is matched to the Table 3 ellipse with the nearest
    centre. Raises :class:`~conic_planner.InputError` if the count differs.
    """
    from .detection import detect_ellipses
    from .exceptions import InputError

    found = detect_ellipses(paper.scene_image(scene), **detect_options)
    table = paper.SCENES[scene]
    if len(found) != len(table):
        raise InputError(
            f"detection found {len(found)} ellipses in Scene {scene}, Table 3 lists {len(table)}"
        )
    ordered = []
    for ref in table:
        best = min(found, key=lambda e: np.hypot(e.xc - ref.xc, e.yc - ref.yc))
        found.remove(best)
        ordered.append(best)
    return tuple(ordered)


def _fmt_x(x) -> str:
    return "(" + ", ".join(f"{v:6.1f}" for v in x) + ")"


def format_table(rows: Sequence[ExampleComparison]) -> str:
    """Table 4 side by side: per cone the paper's J and X next to ours."""
    lines = [
        f"{'Ex':<5}{'cone':>4}  {'J paper':>8} {'J ours':>8} {'|dJ|':>7}  "
        f"{'X paper':<26}{'X ours':<26}{'|dX|':>6}  {'status':<9}"
    ]
    lines.append("-" * len(lines[0]))
    for row in rows:
        ex = row.example
        for i, cone in enumerate(row.result.cones):
            ours_j = f"{cone.cost:8.3f}" if cone.found else f"{'-':>8}"
            ours_x = _fmt_x(cone.position) if cone.found else "-"
            lines.append(
                f"{ex.name if i == 0 else '':<5}{i + 1:>4}  {ex.costs[i]:8.3f} {ours_j} "
                f"{row.cost_errors[i]:7.4f}  {_fmt_x(ex.positions[i]):<26}{ours_x:<26}"
                f"{row.position_errors[i]:6.2f}  {cone.status:<9}"
            )
        ours = "none" if row.result.best_index is None else str(row.result.best_index + 1)
        mark = "ok" if row.selection_matches else "DIFFERS"
        lines.append(f"{'':<5}selected: paper {ex.selected + 1}, ours {ours}  [{mark}]")
    n_ok = sum(r.selection_matches for r in rows)
    max_dj = max(max(r.cost_errors) for r in rows)
    max_dx = max(max(r.position_errors) for r in rows)
    lines.append("")
    lines.append(
        f"selection matches in {n_ok}/{len(rows)} examples; "
        f"max |dJ| = {max_dj:.4f}, max |dX| = {max_dx:.2f} m"
    )
    return "\n".join(lines)
