"""The examples of docs/plants.md run as written."""

import re
from pathlib import Path

import numpy as np

DOC = Path(__file__).resolve().parents[1] / "docs" / "plants.md"


def test_plants_doc_examples_run(capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert len(blocks) >= 4
    namespace: dict = {}
    for i, block in enumerate(blocks):
        exec(compile(block, f"docs/plants.md[{i}]", "exec"), namespace)
    assert "prandtl-ishlinskii" in capsys.readouterr().out
    assert np.all(np.isfinite(namespace["y"]))
    assert namespace["y"].shape == (1600,)
