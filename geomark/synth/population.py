"""A synthetic population real in its proportions: CAESAR-like sites, ANSUR II
people, and the fit of the anny body to each of them.

A subject is made from a real adult: a site is chosen (its gender mix and
stature level, thesis Tables 1 and 4), an ANSUR II person of the drawn gender
is drawn with the site's stature shift, and anny's phenotype and local-change
blend shapes are fitted (gradient descent through the differentiable model) so
that the synthetic body has that person's stature, malleolus, knee and
trochanter heights, upper-arm and forearm lengths, biacromial and bicristal
breadths (the latter through the ASIS breadth) and mass. The body
measurements are taken on the model the way ANSUR takes them, on landmark
vertices (:mod:`geomark.synth.landmarks`), standing.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._validation import check_rng
from ..ansur import FIT_MEASURES, load_ansur
from ..errors import InputError, require
from ..units import SITE_PLATFORM_OFFSETS
from .body import LOCAL_CHANGES, LOCAL_RANGE, PHENOTYPE_NAMES, Pose

#: The three CAESAR sites. ``male_fraction``: share of men (after thesis
#: Table 4, CAESAR's gender mix per site; the exact counts were not at hand
#: here, so these are ASSUMED round values of that table's mix).
#: ``stature_shift``: mean stature relative to ANSUR II (US Army), mm; the order
#: follows thesis Table 1 (the Netherlands tallest, Italy shortest) and the
#: sizes are ASSUMED from national means (Dutch ~ +50 mm, Italians ~ −30 mm
#: relative to US adults). ``scanner``: the site's whole-body scanner settings
#: (:mod:`geomark.synth.scanner`); platform offsets come from
#: :data:`geomark.units.SITE_PLATFORM_OFFSETS` (992–1000 mm, thesis Table 8,
#: the per-site split ASSUMED), resolution and noise are ASSUMED too.
SITES = {
    "north_america": {
        "male_fraction": 0.47,
        "stature_shift": 0.0,
        "scanner": {
            "platform_offset": SITE_PLATFORM_OFFSETS["north_america"],
            "noise": 1.0,
            "step": 2.0,
            "dropout": 0.02,
        },
    },
    "italy": {
        "male_fraction": 0.50,
        "stature_shift": -30.0,
        "scanner": {
            "platform_offset": SITE_PLATFORM_OFFSETS["italy"],
            "noise": 1.2,
            "step": 2.0,
            "dropout": 0.03,
        },
    },
    "netherlands": {
        "male_fraction": 0.48,
        "stature_shift": 50.0,
        "scanner": {
            "platform_offset": SITE_PLATFORM_OFFSETS["netherlands"],
            "noise": 0.8,
            "step": 1.8,
            "dropout": 0.02,
        },
    },
}

#: Ratio of the distance between the two ASIS to the bicristal breadth (ASSUMED
#: from pelvimetry: interspinous ~24-26 cm, intercristal ~27-29 cm). ANSUR has
#: no ASIS breadth; the body's ASIS landmarks are fitted to this share of the
#: person's bicristal breadth, so the hip joint centres (0.36 of the ASIS
#: distance from the midline, thesis eq. 16) follow the real pelvis.
SPINOUS_TO_CRISTAL = 0.88

#: Body density, kg/m^3 (whole body including lung air, about 1.0-1.07 kg/L).
BODY_DENSITY = 1010.0

#: Weight of each fitted measure in the fit's loss: 1 / tolerance (mm, kg).
_SCALE = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])

#: Pull of the fit towards average phenotypes and no local change: a 0.1 change
#: costs as much as 1 mm of misfit, so exact fits are preferred but, among
#: them, the least unusual body.
_PULL = 3.0


@dataclasses.dataclass
class Person:
    """A drawn ANSUR II person and the site they stand for."""

    subject_id: int
    male: bool
    age: float
    site: str
    measures: dict


@dataclasses.dataclass
class Fit:
    """Fitted shape parameters of one or more bodies.

    Attributes
    ----------
    phenotype : list of dict
    local_changes : list of dict
    measured : (b, 9) float
        The fitted bodies' ANSUR measures (:data:`FIT_MEASURES`).
    target : (b, 9) float
    """

    phenotype: list
    local_changes: list
    measured: np.ndarray
    target: np.ndarray

    @property
    def residuals(self):
        """(b, 9) float : measured − target (mm; kg for mass)."""
        return self.measured - self.target


def draw_person(rng, *, site=None, male=None, ansur=None):
    """Draw a real adult for a site.

    Parameters
    ----------
    rng : int or numpy.random.Generator
    site : str, optional
        One of :data:`SITES`; when None drawn in proportion to the sites'
        CAESAR sizes (ASSUMED round values: about 2,400 / 800 / 1,250
        subjects for North America / Italy / the Netherlands).
    male : bool, optional
        Force the gender; by default drawn with the site's gender mix.
    ansur : Ansur, optional
        Default :func:`load_ansur` ().

    Returns
    -------
    Person

    Notes
    -----
    The stature shift reweights the real people (exponential tilting of the
    stature distribution), so every subject stays a real, internally
    consistent person while the site's mean stature moves by its shift.
    """
    rng = check_rng(rng)
    ansur = load_ansur() if ansur is None else ansur
    if site is None:
        sizes = np.array([2400.0, 800.0, 1250.0])
        site = list(SITES)[rng.choice(3, p=sizes / sizes.sum())]
    if site not in SITES:
        raise InputError(f"expected a site from {sorted(SITES)}, got {site!r}")
    spec = SITES[site]
    drawn = bool(rng.random() < spec["male_fraction"])
    male = drawn if male is None else bool(male)
    idx = np.flatnonzero(ansur.male == male)
    stature = ansur.columns["stature"][idx]
    sd = stature.std()
    weights = np.exp(spec["stature_shift"] * (stature - stature.mean()) / sd**2)
    pick = idx[rng.choice(len(idx), p=weights / weights.sum())]
    return Person(
        subject_id=int(ansur.subject_id[pick]),
        male=male,
        age=float(ansur.age[pick]),
        site=site,
        measures={name: float(ansur.columns[name][pick]) for name in FIT_MEASURES},
    )


def anny_age(years):
    """anny's age parameter for an adult age in years (anny's own age anchors:
    0.77 at 18, 0.83 at 64, linear between)."""
    years = np.clip(np.asarray(years, dtype=np.float64), 18.0, 64.0)
    return 0.77 + (years - 18.0) / 46.0 * 0.06


def fit_bodies(people, *, steps=30, gender=None):
    """Fit anny to people's ANSUR measures, all at once.

    Parameters
    ----------
    people : list of Person
    steps : int
        Most Levenberg–Marquardt iterations (it stops once no body gains).
    gender : (b,) float, optional
        anny gender parameter per person; default 0.0 for men, 1.0 for women.

    Returns
    -------
    Fit
    """
    from .body import one_torch_thread

    with one_torch_thread():
        return _fit_bodies(people, steps=steps, gender=gender)


def _fit_bodies(people, *, steps, gender):
    torch = require("torch", "synth")
    from .body import body_model

    model = body_model()
    b = len(people)
    target = np.array([[p.measures[n] for n in FIT_MEASURES] for p in people])
    gender = np.array([0.0 if p.male else 1.0 for p in people]) if gender is None else gender
    fixed = torch.tensor(
        np.column_stack([gender, anny_age([p.age for p in people])]), dtype=torch.float64
    )
    # Start from the phenotype the person's build suggests (weight from BMI,
    # height from stature), away from anny's interpolation anchors.
    stature = target[:, 0] / 1000.0
    bmi = target[:, -1] / stature**2
    start = np.column_stack(
        [
            np.full(b, 0.52),
            np.clip(0.5 + (bmi - 24.0) / 16.0, 0.05, 0.95),
            np.clip(0.5 + (stature - np.where(gender < 0.5, 1.76, 1.63)) / 0.25, 0.05, 0.95),
            np.full(b, 0.52),
        ]
    )
    x = torch.tensor(
        np.column_stack([np.log(start / (1 - start)), np.zeros((b, len(LOCAL_CHANGES)))]),
        dtype=torch.float64,
    )
    target_t = torch.tensor(target, dtype=torch.float64)
    scale = torch.tensor(_SCALE, dtype=torch.float64)
    damping = torch.full((b, 1, 1), 1e-2, dtype=torch.float64)
    cost = None
    stalled = 0
    for _ in range(steps):
        # Levenberg-Marquardt on every body at once (the bodies are independent,
        # so the Jacobian of the summed residual j gives each body's row j).
        x = x.detach().requires_grad_(True)
        phen, local = _constrain(torch, fixed, x)
        # Lengths and mass have separate graphs: each Jacobian row then runs
        # back through its own graph only (the mass one is the costly one).
        lengths = (body_lengths(model, phen, local) - target_t[:, :-1]) * scale[:-1]
        mass = (body_mass(model, phen, local) - target_t[:, -1]) * scale[-1]
        rows = [
            torch.autograd.grad(lengths[:, j].sum(), x, retain_graph=True)[0]
            for j in range(lengths.shape[1])
        ]
        rows.append(torch.autograd.grad(mass.sum(), x)[0])
        fitted = torch.cat([lengths, mass[:, None]], dim=1)
        # The pulls' Jacobian is diagonal: d sigmoid = s (1 - s), d r tanh = r (1 - tanh^2).
        with torch.no_grad():
            pull = torch.cat([_PULL * (phen[:, 2:] - 0.5), _PULL * local], dim=1)
            slope = torch.cat(
                [phen[:, 2:] * (1 - phen[:, 2:]), LOCAL_RANGE * (1 - (local / LOCAL_RANGE) ** 2)],
                dim=1,
            )
            jac = torch.cat([torch.stack(rows, dim=1), torch.diag_embed(_PULL * slope)], dim=1)
            residual = torch.cat([fitted, pull], dim=1)
        r = residual.detach()
        if cost is None:
            cost = (r**2).sum(1)
        jt = jac.transpose(1, 2)
        normal = jt @ jac
        diag = torch.diag_embed(torch.diagonal(normal, dim1=1, dim2=2) + 1e-9)
        step = torch.linalg.solve(normal + damping * diag, -(jt @ r[..., None]))[..., 0]
        with torch.no_grad():
            trial = x + step
            new_cost = (_residuals(torch, model, fixed, trial, target_t, scale) ** 2).sum(1)
            better = new_cost < cost
            gain = torch.where(better, cost - new_cost, torch.zeros_like(cost)).max()
            x = torch.where(better[:, None], trial, x)
            cost = torch.where(better, new_cost, cost)
            damping = torch.where(better[:, None, None], damping / 3, damping * 4)
        # Converged: three iterations in a row without a gain of 0.01 mm^2.
        stalled = stalled + 1 if gain < 1e-2 else 0
        if stalled == 3:
            break
    with torch.no_grad():
        phen, local = _constrain(torch, fixed, x)
        measured = body_measures(model, phen, local).numpy()
    phen, local = phen.numpy(), local.numpy()
    return Fit(
        phenotype=[dict(zip(PHENOTYPE_NAMES, map(float, row))) for row in phen],
        local_changes=[dict(zip(LOCAL_CHANGES, map(float, row))) for row in local],
        measured=measured,
        target=target,
    )


def body_measures(model, phenotype, local_changes):
    """The ANSUR measures (:data:`FIT_MEASURES`) of bodies, differentiable.

    Taken standing in the reference CAESAR pose, on landmark vertices:
    heights above the lowest sole vertex, lengths between landmarks, breadths
    between the left and right landmark, mass from the rest mesh volume.

    Returns
    -------
    (b, 9) torch tensor, mm and kg.
    """
    torch = require("torch", "synth")
    lengths = body_lengths(model, phenotype, local_changes)
    return torch.cat([lengths, body_mass(model, phenotype, local_changes)[:, None]], dim=1)


def body_lengths(model, phenotype, local_changes):
    """(b, 8) torch tensor: the 8 length measures of :func:`body_measures`, mm."""
    torch = require("torch", "synth")
    from .body import posed_model

    subset, slots = _measure_vertices()
    out = posed_model(model, phenotype, local_changes, [Pose()], vertex_subset=subset)
    v = out["vertices"] * 1000.0

    def at(name):
        return v[:, slots[name]]

    floor = v[:, slots["sole"], 2].min(dim=1).values
    top = v[:, slots["crown"], 2].max(dim=1).values

    def height(name):
        return 0.5 * (at(f"Lt. {name}")[:, 2] + at(f"Rt. {name}")[:, 2]) - floor

    def length(a, b):
        return 0.5 * sum(
            torch.linalg.norm(at(f"{s} {a}") - at(f"{s} {b}"), dim=-1) for s in ("Lt.", "Rt.")
        )

    def breadth(name):
        return torch.linalg.norm(at(f"Lt. {name}") - at(f"Rt. {name}"), dim=-1)

    return torch.stack(
        [
            top - floor,
            height("Lateral Malleolus"),
            height("Femoral Lateral Epicn"),
            height("Trochanterion"),
            length("Acromion", "Radiale"),
            length("Radiale", "Radial Styloid"),
            breadth("Acromion"),
            breadth("ASIS") / SPINOUS_TO_CRISTAL,
        ],
        dim=1,
    )


def body_mass(model, phenotype, local_changes):
    """(b,) mass in kg from the closed rest mesh's volume and :data:`BODY_DENSITY`."""
    torch = require("torch", "synth")
    from .body import blend_coefficients

    coeffs = blend_coefficients(model, phenotype, local_changes)
    # float32 is ample for a volume (relative error ~1e-6) and 3x faster here.
    if not hasattr(model, "_geomark_volume_data"):
        k = model.blendshapes.shape[0]
        model._geomark_volume_data = (
            model.template_vertices.float().reshape(-1),
            model.blendshapes.float().reshape(k, -1),
            torch.as_tensor(model.faces).reshape(-1),
        )
    template, shapes, corners = model._geomark_volume_data
    rest = (template + coeffs.float() @ shapes).reshape(len(coeffs), -1, 3)
    tri = rest.index_select(1, corners).reshape(len(coeffs), -1, 3, 3)
    v0, v1, v2 = tri.unbind(2)
    volume = (torch.linalg.cross(v0, v1) * v2).sum((-1, -2)).abs() / 6.0
    return volume.double() * BODY_DENSITY


def _constrain(torch, fixed, x):
    """Phenotype in [0, 1] and local changes within ±LOCAL_RANGE from free parameters."""
    phen = torch.cat([fixed, torch.sigmoid(x[:, :4])], dim=1)
    return phen, LOCAL_RANGE * torch.tanh(x[:, 4:])


def _residuals(torch, model, fixed, x, target, scale):
    """(b, 9 + 4 + k) scaled fit residuals plus the pulls towards average shapes."""
    phen, local = _constrain(torch, fixed, x)
    measured = body_measures(model, phen, local)
    return torch.cat(
        [(measured - target) * scale, _PULL * (phen[:, 2:] - 0.5), _PULL * local], dim=1
    )


def _measure_vertices():
    """Vertex subset for :func:`body_measures` and where each landmark sits in it."""
    from .landmarks import landmark_vertices, reference_regions

    lv = landmark_vertices()
    regions = reference_regions()
    names = list(lv)
    subset = [lv[n] for n in names]
    slots = {n: i for i, n in enumerate(names)}
    for region in ("sole", "crown"):
        start = len(subset)
        subset.extend(regions[region])
        slots[region] = list(range(start, len(subset)))
    return np.array(subset), slots


def population_features(n, rng, *, site=None, steps=30, ansur=None):
    """Fit ``n`` drawn people and return their truth-marker features, fast.

    Only the landmark vertices are posed (no mesh, no scan), so a population
    of a few hundred takes minutes; the numbers are those the full subjects
    of :func:`geomark.synth.make_subject` would give for the same fits.

    Parameters
    ----------
    n : int
    rng : int or numpy.random.Generator
    site : str, optional
    steps : int
        Fit iterations.
    ansur : Ansur, optional

    Returns
    -------
    features : (n, 12) float
        Thesis Table 3 features of the truth markers, DESIGN.md order.
    ansur_features : (n, 12) float
        The same people's ANSUR protocol features.
    male : (n,) bool
    fit : Fit
    """
    torch = require("torch", "synth")
    from ..features import segment_features
    from ..truth import truth_markers
    from .body import body_model, posed_model, sample_pose, shape_tensors
    from .landmarks import landmark_vertices, reference_regions

    rng = check_rng(rng)
    ansur = load_ansur() if ansur is None else ansur
    people = [draw_person(rng, site=site, ansur=ansur) for _ in range(n)]
    poses = [sample_pose(rng) for _ in range(n)]
    fit = fit_bodies(people, steps=steps)
    lv = landmark_vertices()
    names = list(lv)
    regions = reference_regions()
    subset = np.array([lv[k] for k in names] + list(regions["sole"]) + list(regions["crown"]))
    n_marks, n_sole = len(names), len(regions["sole"])
    tensors = [shape_tensors(p, lc) for p, lc in zip(fit.phenotype, fit.local_changes)]
    phen = torch.cat([t[0] for t in tensors])
    local = torch.cat([t[1] for t in tensors])
    with torch.no_grad():
        v = posed_model(body_model(), phen, local, poses, vertex_subset=subset)["vertices"]
    v = v.numpy() * 1000.0
    markers, statures = [], []
    for row in v:
        floor = row[n_marks : n_marks + n_sole, 2].min()
        row = row - np.array([0.0, 0.0, floor])
        markers.append(truth_markers(dict(zip(names, row[:n_marks]))))
        statures.append(row[n_marks + n_sole :, 2].max())
    features = segment_features(markers, statures=statures)
    index = {sid: i for i, sid in enumerate(ansur.subject_id)}
    rows = [index[p.subject_id] for p in people]
    table = ansur.protocol_features()
    return features, table[rows], np.array([p.male for p in people]), fit
