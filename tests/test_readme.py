"""The README's and the docs' Python examples run as written and say what they claim."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_examples_run():
    # Fenced blocks, also those indented inside a list item (dedented to run).
    fences = re.findall(r"^( *)```python\n(.*?)^\1```", README.read_text(), flags=re.S | re.M)
    blocks = [textwrap.dedent(body) for _, body in fences]
    assert len(blocks) >= 2, "the README must keep its Python examples"
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)
    result = namespace["result"]
    assert result.best_index == 0  # as the comment in the README says (Ex V)
    assert result.best.status == "optimal"
    assert len(namespace["ellipses"]) == 2  # Scene B's two regions
    assert namespace["step"].status == "optimal"  # plan -> reference -> MPC
    cone = result.cones[0].cone
    assert cone.contains(result.best.position)  # the plan lies in its cone (eq. (12))
    run = namespace["run"]
    assert len(run.log) == 50 and 0.0 <= run.metrics.good_fraction <= 1.0


def test_the_docs_examples_run():
    # Each page's blocks run in order in one namespace, as a reader would paste them.
    docs = README.parent / "docs"
    ran = 0
    for page in sorted(docs.glob("*.md")):
        fences = re.findall(r"^( *)```python\n(.*?)^\1```", page.read_text(), flags=re.S | re.M)
        namespace: dict = {}
        for _, body in fences:
            exec(compile(textwrap.dedent(body), str(page), "exec"), namespace)
            ran += 1
    assert ran >= 3, "the docs must keep their Python examples"
