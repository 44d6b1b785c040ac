"""The README's Python examples run as written, from the repository root."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```python\n(.*?)```", README, flags=re.S)


def test_readme_has_python_examples():
    assert BLOCKS, "README.md lost its Python examples"


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index, monkeypatch):
    monkeypatch.chdir(ROOT)
    namespace = {}
    exec(compile(BLOCKS[index], f"README.md block {index}", "exec"), namespace)
    # every block that makes features must make finite ones, in mm
    for name, value in namespace.items():
        if name.startswith("features"):
            features = np.asarray(value)
            assert features.shape[-1] == 12 and np.isfinite(features).all(), name
            assert (features[..., -1] > 800).all(), "height feature not in mm"


def test_readme_points_only_inside_the_repository():
    # users clone the repository alone: nothing may send them outside it
    assert "../" not in README
    for link in re.findall(r"\]\(([^)#]+)", README):
        if not link.startswith(("http://", "https://")):
            assert (ROOT / link).exists(), link
