"""The README's Python example runs as written and says what it claims."""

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
    assert namespace["f"].initialised  # the control-loop section's filter
