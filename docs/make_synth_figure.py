"""Make docs/figures/synth_subjects.png from the shipped data_samples/.

Each subject is shown from the front and from its left side: its scan points
(grey), its CAESAR landmarks (red dots), the truth markers computed from them
by geomark.truth (blue crosses) and the rig joints of the body model (green
plus signs). Needs no torch: it reads only the sample files.

Run from the repository root::

    python docs/make_synth_figure.py
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from geomark.io import read_landmarks, read_scan  # noqa: E402
from geomark.truth import truth_markers  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "data_samples"
OUT = ROOT / "docs" / "figures" / "synth_subjects.png"


def main(stems=("subject_000", "subject_001", "subject_002", "subject_004")):
    fig = plt.figure(figsize=(3.6 * len(stems), 4.6))
    grid = fig.add_gridspec(1, 2 * len(stems), width_ratios=[1120, 610] * len(stems))
    first = None
    for k, stem in enumerate(stems):
        scan = read_scan(SAMPLES / f"{stem}.ply")
        record = json.loads((SAMPLES / f"{stem}.json").read_text())
        landmarks = read_landmarks(SAMPLES / f"{stem}.lnd")
        truth = truth_markers(landmarks).to_array()
        marks = np.array(list(landmarks.points.values()))
        joints = np.array(list(record["rig_joints"].values()))
        # Heights above the floor, so subjects scanned with a platform offset
        # share the axes with the others.
        lift = np.array([0.0, 0.0, -record["frame"]["floor"]])
        points = scan.points[:: max(1, len(scan.points) // 25000)] + lift
        notes = []
        if record["scanner"]["platform"]:
            notes.append("platform in view")
        if record["scanner"]["drop_regions"]:
            notes.append("left hand missing")
        title = (
            f"{stem}: {record['gender']}, {record['site'].replace('_', ' ')}\n"
            f"{record['stature']:.0f} mm, {len(scan.points) / 1000:.0f} k points"
            + (f"\n{', '.join(notes)}" if notes else "")
        )
        for view, axis in enumerate((0, 1)):
            ax = fig.add_subplot(grid[0, 2 * k + view])
            first = first or ax
            ax.scatter(points[:, axis], points[:, 2], s=0.04, c="0.7", rasterized=True)
            ax.scatter(marks[:, axis], marks[:, 2] + lift[2], s=8, c="tab:red", label="landmark")
            ax.scatter(
                truth[:, axis],
                truth[:, 2] + lift[2],
                s=36,
                c="tab:blue",
                marker="x",
                label="truth marker",
            )
            ax.scatter(
                joints[:, axis],
                joints[:, 2] + lift[2],
                s=36,
                c="tab:green",
                marker="+",
                label="rig joint",
            )
            ax.set_xlim((-560, 560) if view == 0 else (-330, 280))
            ax.set_ylim(-120, 1950)
            ax.set_aspect("equal")
            ax.set_xlabel("x (mm, left)" if view == 0 else "y (mm, back)", fontsize=8)
            ax.tick_params(labelsize=7)
            if view == 0:
                ax.set_title(title, fontsize=8, loc="left")
            else:
                ax.tick_params(labelleft=False)
    first.set_ylabel("height above floor (mm)", fontsize=8)
    first.legend(loc="lower left", fontsize=6, markerscale=1.0)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(OUT)


if __name__ == "__main__":
    main()
