"""geomark stands on its own: nothing in the repository reaches outside it."""

from __future__ import annotations

import re
from pathlib import Path

from geomark.ansur import ANSUR_ENV, ansur_dir, load_ansur

ROOT = Path(__file__).resolve().parents[1]
TEXT_SUFFIXES = {".py", ".md", ".toml", ".sh", ".cfg", ".txt", ".json", ""}


def _repository_text_files():
    for folder in (
        "geomark",
        "tests",
        "benchmarks",
        "docs",
        "scripts",
        "data_samples",
        ".ci",
        "notebooks",
    ):
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and path.suffix in TEXT_SUFFIXES and "__pycache__" not in path.parts:
                yield path
    yield from (ROOT / name for name in ("README.md", "Makefile", "pyproject.toml"))


def test_no_file_points_outside_the_repository():
    # the project's own data and notes live inside it; a path climbing out of
    # the checkout to a sibling folder works only on the developers' machines
    outside = re.compile(r"\.\./+shared|parents\[2\]\s*/\s*['\"]shared")
    offenders = [
        str(path.relative_to(ROOT))
        for path in _repository_text_files()
        if path != Path(__file__)
        and outside.search(path.read_text(encoding="utf-8", errors="ignore"))
    ]
    assert offenders == []


def test_ansur_ships_inside_the_package(monkeypatch):
    monkeypatch.delenv(ANSUR_ENV, raising=False)
    directory = ansur_dir()
    assert directory.is_relative_to(ROOT / "geomark") and (directory / "README.md").is_file()
    ansur = load_ansur()
    # the public release: 4,082 men and 1,986 women, statures in mm
    assert int(ansur.male.sum()) == 4082 and int((~ansur.male).sum()) == 1986
    assert 1700 < ansur.columns["stature"][ansur.male].mean() < 1800
