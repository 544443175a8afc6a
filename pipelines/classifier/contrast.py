"""Where physics makes the material classes hard to tell apart: the echo contrast of each pipe.

A pipe's first echo is the reflection at its top. At normal incidence on a boundary from a
medium of relative permittivity eps_1 into one of eps_2 the electric field reflects with

    R = (sqrt(eps_1) - sqrt(eps_2)) / (sqrt(eps_1) + sqrt(eps_2)),

and a perfect conductor (metal) reflects with R = -1. The soil around the pipe
(``soil_eps``, per B-scan from the ground truth, see
:func:`pipelines.classifier.data.soil_permittivity`) sets every coefficient but the metal's:

- PVC (eps_r 4.0) and concrete (4.94) differ in R by about 0.05 in any soil (0.048 at soil
  eps_r 16, 0.053 at 2.8): amplitudes 15 % (soil eps_r 16) to 35 % (eps_r 9) apart, and both
  change sign where the soil's permittivity crosses theirs (dry sand, :data:`SOIL_BANDS`);
- a hollow pipe's wall is a tenth of its diameter, thinner than a wavelength, so its echo is
  mostly the fill's: water (eps_r 80) always reflects with metal's polarity and |R| of
  0.3-0.7; air with the opposite polarity;
- the echo's amplitude also carries the two-way loss through the soil, which the classifier
  does not know; :func:`amplitude_overlap` measures how far that loss blurs metal against
  water-filled pipes in the stored B-scans.

Pure functions: arrays in, dicts of plain numbers out (for ``metrics.json``).
"""

from __future__ import annotations

import numpy as np

from pipelines.scenes.pipes import FILL_MATERIALS, PIPE_MATERIALS

#: Relative permittivities of the dielectric pipe materials and the fills, as the scenes build them.
WALL_EPS: dict[str, float] = {k: m.eps_r for k, m in PIPE_MATERIALS.items() if not m.pec}
FILL_EPS: dict[str, float] = {k: m.eps_r for k, m in FILL_MATERIALS.items()}
#: Soil permittivity bands of :func:`soil_bands`: where a solid PVC and a solid concrete pipe
#: echo with metal's polarity (both below the soil's eps_r 4.0), with opposite polarities
#: (between the two permittivities), or both with the opposite polarity, concrete's fainter.
SOIL_EPS_EDGES: tuple[float, ...] = (0.0, WALL_EPS["pvc"], WALL_EPS["concrete"], 8.0, np.inf)
SOIL_BANDS: tuple[str, ...] = ("soil eps_r < 4: both echo with metal's polarity",
                               "soil eps_r 4-4.94: PVC and concrete of opposite polarity",
                               "soil eps_r 4.94-8: same polarity, concrete fainter",
                               "soil eps_r >= 8: same polarity, |R| within 0.05")
#: |R| below which an echo is called faint in :func:`contrast_table`.
FAINT = 0.05


def reflection_coefficient(eps_1: np.ndarray | float, eps_2: np.ndarray | float) -> np.ndarray:
    """Normal-incidence reflection coefficient of the electric field going from relative
    permittivity ``eps_1`` into ``eps_2`` (lossless, non-magnetic); broadcasts; float64."""
    n1, n2 = np.sqrt(np.asarray(eps_1, dtype=np.float64)), np.sqrt(np.asarray(eps_2, dtype=np.float64))
    return (n1 - n2) / (n1 + n2)


def top_echo_coefficient(material: str, fill: str, soil_eps: np.ndarray | float) -> np.ndarray:
    """R of a pipe's top in soil of ``soil_eps``: -1 for metal; the wall's R for a solid pipe;
    the fill's R for a hollow one (thin-wall limit, module doc). float64, shape of soil_eps."""
    eps = np.asarray(soil_eps, dtype=np.float64)
    if material == "metal":
        return np.full(eps.shape, -1.0)
    if material not in WALL_EPS:
        raise ValueError(f"unknown pipe material {material!r} (known: metal, {', '.join(WALL_EPS)})")
    if fill == "solid":
        return reflection_coefficient(eps, WALL_EPS[material])
    if fill not in FILL_EPS:
        raise ValueError(f"unknown pipe fill {fill!r} (known: solid, {', '.join(FILL_EPS)})")
    return reflection_coefficient(eps, FILL_EPS[fill])


def pvc_concrete_gap(soil_eps: np.ndarray | float) -> np.ndarray:
    """|R_pvc - R_concrete| of solid pipes in soil of ``soil_eps`` (float64)."""
    r_pvc = reflection_coefficient(soil_eps, WALL_EPS["pvc"])
    return np.abs(r_pvc - reflection_coefficient(soil_eps, WALL_EPS["concrete"]))


def soil_bands(soil_eps: np.ndarray) -> np.ndarray:
    """Index (0 .. len(SOIL_BANDS) - 1) of each B-scan's soil-permittivity band
    (:data:`SOIL_BANDS`); -1 where ``soil_eps`` is NaN."""
    eps = np.asarray(soil_eps, dtype=np.float64)
    idx = np.clip(np.searchsorted(SOIL_EPS_EDGES, eps, side="right") - 1, 0, len(SOIL_BANDS) - 1)
    return np.where(np.isfinite(eps), idx, -1)


def contrast_table(soil_eps: np.ndarray, medium: np.ndarray) -> dict[str, dict]:
    """Per medium (and "all"): n, soil eps_r percentiles (10, 50, 90), the median R of a solid
    PVC and concrete pipe and of water and air fills, the median |R_pvc - R_concrete|, and the
    shares of B-scans where a solid PVC / concrete echo is faint (|R| < FAINT) or has metal's
    polarity (R < 0). ``soil_eps`` (N,) (NaNs skipped), ``medium`` (N,) str."""
    eps = np.asarray(soil_eps, dtype=np.float64)
    med = np.asarray(medium).astype(str)
    out: dict[str, dict] = {}
    for name in sorted(set(med.tolist())) + ["all"]:
        m = np.isfinite(eps) & ((med == name) if name != "all" else True)
        e = eps[m]
        if not e.size:
            out[name] = {"n": 0}
            continue
        r_pvc, r_con = reflection_coefficient(e, WALL_EPS["pvc"]), reflection_coefficient(e, WALL_EPS["concrete"])
        r_water, r_air = reflection_coefficient(e, FILL_EPS["water"]), reflection_coefficient(e, FILL_EPS["air"])
        out[name] = {
            "n": int(e.size),
            "soil_eps_p10_p50_p90": [float(v) for v in np.percentile(e, [10, 50, 90])],
            "median_R": {"metal": -1.0, "pvc_solid": float(np.median(r_pvc)), "concrete_solid": float(np.median(r_con)),
                         "water_fill": float(np.median(r_water)), "air_fill": float(np.median(r_air))},
            "median_pvc_concrete_gap": float(np.median(np.abs(r_pvc - r_con))),
            "share_faint": {"pvc_solid": float(np.mean(np.abs(r_pvc) < FAINT)),
                            "concrete_solid": float(np.mean(np.abs(r_con) < FAINT))},
            "share_metal_polarity": {"pvc_solid": float(np.mean(r_pvc < 0)),
                                     "concrete_solid": float(np.mean(r_con < 0)),
                                     "water_fill": float(np.mean(r_water < 0)),
                                     "air_fill": float(np.mean(r_air < 0))},
        }
    return out


def amplitude_overlap(log_peak: np.ndarray, is_metal: np.ndarray, fill: np.ndarray) -> dict[str, dict]:
    """How much the echo amplitude alone separates metal from each non-metal fill.

    log_peak (N,): log10 of the truth box's peak over the direct wave's peak
    (:func:`pipelines.classifier.separability.crop_features`); is_metal (N,) bool; fill (N,) str.
    For metal and for the non-metal pipes of each fill: n and the 10/50/90th percentiles of
    log_peak; ``share_inside_metal_range``: the share of those non-metal echoes inside metal's
    10-90 % range (an amplitude threshold cannot tell them apart)."""
    lp = np.asarray(log_peak, dtype=np.float64)
    metal = np.asarray(is_metal, dtype=bool)
    fills = np.asarray(fill).astype(str)
    ok = np.isfinite(lp)
    out: dict[str, dict] = {}
    mlp = lp[ok & metal]
    if not mlp.size:
        return {"metal": {"n": 0}}
    lo, hi = np.percentile(mlp, [10, 90])
    out["metal"] = {"n": int(mlp.size), "log_peak_p10_p50_p90": [float(v) for v in np.percentile(mlp, [10, 50, 90])]}
    for f in sorted(set(fills[~metal].tolist())):
        v = lp[ok & ~metal & (fills == f)]
        if not v.size:
            continue
        out[f"non-metal, {f}"] = {"n": int(v.size),
                                  "log_peak_p10_p50_p90": [float(x) for x in np.percentile(v, [10, 50, 90])],
                                  "share_inside_metal_range": float(np.mean((v >= lo) & (v <= hi)))}
    return out


__all__ = ["FAINT", "FILL_EPS", "SOIL_BANDS", "SOIL_EPS_EDGES", "WALL_EPS", "amplitude_overlap", "contrast_table",
           "pvc_concrete_gap", "reflection_coefficient", "soil_bands", "top_echo_coefficient"]
