"""Shared helpers for the tests: landmark sets with known answers, CLI runner."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from geomark.truth import required_landmarks

#: The shipped sample subjects (scan, landmarks, truth JSON).
SAMPLES = Path(__file__).resolve().parents[1] / "data_samples"

#: A constructed landmark set (mm, CAESAR frame) whose truth markers are known
#: by hand from the definitions in DESIGN.md.
PELVIS = {
    "Lt. ASIS": [120.0, 0.0, 1000.0],
    "Rt. ASIS": [-120.0, 0.0, 1000.0],
    "Lt. PSIS": [50.0, 160.0, 1000.0],
    "Rt. PSIS": [-50.0, 160.0, 1000.0],
}
#: Hip joint centres for PELVIS: PW = 240, ASIS midpoint (0, 0, 1000);
#: 0.36·PW = 86.4 lateral, 0.22·PW = 52.8 posterior (+y), 0.30·PW = 72 inferior.
PELVIS_HIPS = {"left_hip": [86.4, 52.8, 928.0], "right_hip": [-86.4, 52.8, 928.0]}


def constructed_landmarks():
    """Landmarks of a schematic subject and the truth markers expected from them."""
    lm = dict(PELVIS)
    expected = dict(PELVIS_HIPS)
    for side, sign, prefix in (
        ("left", 1.0, "Lt."),
        ("right", -1.0, "Rt."),
    ):
        pairs = {
            "ankle": ("Lateral Malleolus", "Medial Malleolus", 100.0, 70.0),
            "knee": ("Femoral Lateral Epicn", "Femoral Medial Epicn", 500.0, 100.0),
            "wrist": ("Radial Styloid", "Ulnar Styloid", 850.0, 300.0),
            "elbow": ("Humeral Lateral Epicn", "Humeral Medial Epicn", 1100.0, 240.0),
        }
        for joint, (lateral, medial, z, x) in pairs.items():
            lm[f"{prefix} {lateral}"] = [sign * (x + 30.0), 10.0, z]
            lm[f"{prefix} {medial}"] = [sign * (x - 30.0), -10.0, z + 4.0]
            expected[f"{side}_{joint}"] = [sign * x, 0.0, z + 2.0]
        lm[f"{prefix} Acromion"] = [sign * 200.0, 20.0, 1400.0]
        # acromion to humeral lateral epicondyle: (70, 10, 300) → 308.22 mm;
        # 17 % of it is 52.40 mm straight down.
        lm[f"{prefix} Tragion"] = [sign * 70.0, 30.0, 1600.0]
        expected[f"{side}_shoulder"] = [
            sign * 200.0,
            20.0,
            1400.0 - 0.17 * np.sqrt(70**2 + 10**2 + 300**2),
        ]
    expected["head"] = [0.0, 30.0, 1600.0]
    assert set(sum(required_landmarks().values(), [])) <= set(lm)
    return lm, expected


def run_cli(*args, check=False):
    """Run ``python -m geomark ARGS``; return the CompletedProcess (text)."""
    proc = subprocess.run(
        [sys.executable, "-m", "geomark", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"geomark {args} exited {proc.returncode}: {proc.stderr}")
    return proc


def run_main(capfd, argv):
    """Run ``geomark ARGV`` in this process: (exit code, stdout, stderr)."""
    from geomark import cli

    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capfd.readouterr()
    return code, out, err


def rotation_z(degrees):
    """(3, 3) rotation about the vertical."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
