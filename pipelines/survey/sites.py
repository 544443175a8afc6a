"""Survey sites: a simulated 2-D scene laid out under a square survey area (docs/design.md section 7).

Geometry. The survey area is the square [0, A] x [0, A] of the ground plane (metres; x east,
y north). A site's pipe is a straight, infinitely long axis through ``axis_point`` with
direction (cos angle, sin angle). The scene was simulated in 2-D (an infinite cylinder
under a survey line perpendicular to it), so its B-scan is a *trace bank*: trace k was
recorded at the antenna midpoint ``positions[k]`` metres from the pipe axis
(x_k - x_offset, where x_k = -L/2 + k L / (n_traces - 1) is the trace's position on the
simulated line and x_offset the pipe's). A ground point p then sees the bank's trace at
the *signed perpendicular distance* d(p) from p to the axis (:func:`perpendicular_distance`;
positive on the left of the axis direction, so ``angle`` also fixes which side of the axis
is the bank's positive side), linearly interpolated between the two bank traces around d
(:func:`trace_at`). Consequences, as in the field: a line along the pipe records the same
trace over and over (no hyperbola); a line crossing it at angle phi records the bank
stretched by 1 / sin(phi) in traces.

Approximations (documented, deliberate):

* beyond the bank's range (|d| larger than the simulated line reaches on that side) the
  edge trace of that side is returned: the far hyperbola tail beyond the simulated line is
  missing, and far from the pipe every trace is that edge trace (flat, so background removal
  removes it). A bank spans its scene's line (``line_length``: 0.6 m on the smoke preset;
  on the quick preset 1.2-2 m, sized so that the hyperbola's legs fit,
  :mod:`pipelines.scenes.line`);
* linear interpolation between neighbouring traces blends two time-shifted wavelets instead
  of shifting one; the bank's spacing (a few cm) is well below the wavelength, so this is a
  small smear of the hyperbola's flanks;
* the Tx-Rx offset of the simulation lies across the pipe; on an oblique line it would be
  rotated, which a 2-D bank cannot represent (its few cm are ignored).

Sites for training and for testing come from disjoint scenes by construction:
:func:`make_sites` draws training sites from the dataset's ``train`` split and test sites
from its ``test`` split (``val`` when the dataset has no test scenes), and ``generate``
splits by scene.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Site",
    "make_sites",
    "stage_sites",
    "heading_vector",
    "perpendicular_distance",
    "room_along",
    "trace_at",
    "traces_at",
    "synthetic_site",
    "TEST_SPLITS",
]

# Where test sites come from: the first split of this list that has scenes.
TEST_SPLITS: tuple[str, ...] = ("test", "val")


@dataclass(eq=False)
class Site:
    """One survey site: a scene's trace banks placed under a square survey area.

    banks: float32 (F, n_traces, n_samples), the scene's B-scan at each of the F antenna
    frequencies (bank f, trace k, sample j at time j * dt).
    positions: float64 (n_traces,), strictly increasing: trace k's signed distance from the
    pipe axis (m) = x_k - x_offset.
    dt: sample period (s). material: the pipe's material label ("metal", "pvc", "concrete").
    area: side A of the square survey area [0, A]^2 (m).
    axis_point: (x, y) of a point of the pipe axis (m); axis_angle: the axis direction
    (rad, from +x counter-clockwise).
    apex_samples: float64 (F,), the true apex sample (fractional) of each bank, from the
    dataset's ground truth; in_window: bool (F,), whether that apex lies inside the record.
    frequencies: float64 (F,), the antenna centre frequencies (Hz).
    scene_id, split: where the scene came from; scene: its full SceneSpec fields (medium,
    clay, sand, depth, diameter, ...) for evaluation by factor.
    """

    banks: np.ndarray
    positions: np.ndarray
    dt: float
    material: str
    area: float
    axis_point: tuple[float, float]
    axis_angle: float
    apex_samples: np.ndarray
    in_window: np.ndarray
    frequencies: np.ndarray
    scene_id: int = -1
    split: str = ""
    scene: dict = field(default_factory=dict)

    def __post_init__(self):
        self.banks = np.ascontiguousarray(self.banks, dtype=np.float32)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.apex_samples = np.asarray(self.apex_samples, dtype=np.float64).reshape(-1)
        self.in_window = np.asarray(self.in_window, dtype=bool).reshape(-1)
        self.frequencies = np.asarray(self.frequencies, dtype=np.float64).reshape(-1)
        self.axis_point = (float(self.axis_point[0]), float(self.axis_point[1]))
        self.axis_angle = float(self.axis_angle)
        self.area = float(self.area)
        self.dt = float(self.dt)
        if self.banks.ndim != 3 or self.banks.shape[1] < 2 or self.banks.shape[2] < 2:
            raise ValueError(f"site banks must be (F, n_traces >= 2, n_samples >= 2), got {self.banks.shape}")
        f, n, _ = self.banks.shape
        if self.positions.shape != (n,) or not np.all(np.diff(self.positions) > 0):
            raise ValueError(f"site positions must be {n} strictly increasing distances, got shape "
                             f"{self.positions.shape}")
        for name in ("apex_samples", "in_window", "frequencies"):
            if getattr(self, name).shape != (f,):
                raise ValueError(f"site {name} must have one entry per frequency ({f}), got "
                                 f"{getattr(self, name).shape}")
        if not (self.area > 0 and self.dt > 0):
            raise ValueError(f"site area and dt must be positive (got {self.area}, {self.dt})")
        if not np.all(np.isfinite(self.banks)):
            raise ValueError("site banks hold NaN or infinite values")

    @property
    def n_frequencies(self) -> int:
        return int(self.banks.shape[0])

    @property
    def n_traces(self) -> int:
        return int(self.banks.shape[1])

    @property
    def n_samples(self) -> int:
        return int(self.banks.shape[2])

    @property
    def spacing(self) -> float:
        """Mean spacing of the bank's traces (m)."""
        return float((self.positions[-1] - self.positions[0]) / (self.n_traces - 1))

    @property
    def axis_direction(self) -> np.ndarray:
        """Unit vector along the pipe axis."""
        return np.array([math.cos(self.axis_angle), math.sin(self.axis_angle)])


def perpendicular_distance(point, axis_point, angle: float) -> np.ndarray | float:
    """Signed perpendicular distance (m) from ``point`` (x, y) (or an (n, 2) array of points)
    to the line through ``axis_point`` with direction (cos angle, sin angle).

    d = (p - a) . n with the left normal n = (-sin angle, cos angle): positive on the left of
    the axis direction. A float for one point, (n,) float64 for (n, 2) points.
    """
    p = np.asarray(point, dtype=np.float64)
    a = np.asarray(axis_point, dtype=np.float64)
    n = np.array([-math.sin(angle), math.cos(angle)])
    d = (p - a) @ n
    return float(d) if np.ndim(d) == 0 else d


def heading_vector(heading: float) -> np.ndarray:
    """The unit vector (2,) of ``heading`` (rad from +x, counter-clockwise), components below
    1e-12 set to 0 (so that a heading along an axis never drifts off it)."""
    u = np.array([math.cos(heading), math.sin(heading)])
    u[np.abs(u) < 1e-12] = 0.0
    return u


def room_along(pos, heading: float, area: float) -> float:
    """How far (m) from ``pos`` (x, y) along ``heading`` (rad) the square [0, area]^2 extends
    (0 when ``pos`` is on its edge facing outwards)."""
    u = heading_vector(heading)
    room = math.inf
    for i in range(2):
        if u[i] > 0:
            room = min(room, (area - pos[i]) / u[i])
        elif u[i] < 0:
            room = min(room, -pos[i] / u[i])
    return max(room, 0.0)


def traces_at(site: Site, points, freq_index: int) -> np.ndarray:
    """The traces recorded at ground points ``points`` ((n, 2) or (2,)) with configuration
    ``freq_index``: (n, n_samples) float32 (or (n_samples,) for one point). Pure lookup.

    Each point's signed perpendicular distance d to the pipe axis is located in the bank's
    ``positions``; the trace is the linear interpolation of the two bank traces around d.
    Beyond the bank's range the edge trace of that side is returned (module doc).
    """
    if not 0 <= int(freq_index) < site.n_frequencies:
        raise IndexError(f"frequency index {freq_index} out of range for a site with {site.n_frequencies}")
    pts = np.asarray(points, dtype=np.float64)
    single = pts.ndim == 1
    d = np.atleast_1d(perpendicular_distance(pts.reshape(-1, 2), site.axis_point, site.axis_angle))
    pos = site.positions
    bank = site.banks[int(freq_index)]
    dc = np.clip(d, pos[0], pos[-1])
    i = np.clip(np.searchsorted(pos, dc, side="right") - 1, 0, pos.size - 2)
    w = ((dc - pos[i]) / (pos[i + 1] - pos[i]))[:, None]
    out = ((1.0 - w) * bank[i] + w * bank[i + 1]).astype(np.float32)
    return out[0] if single else out


def trace_at(site: Site, point, freq_index: int) -> np.ndarray:
    """The trace (n_samples,) float32 recorded at ground point ``point`` = (x, y) with
    configuration ``freq_index`` (see :func:`traces_at`)."""
    return traces_at(site, np.asarray(point, dtype=np.float64).reshape(2), freq_index)


def _random_axis(rng: np.random.Generator, area: float, central: float) -> tuple[tuple[float, float], float]:
    lo, hi = area * (1.0 - central) / 2.0, area * (1.0 + central) / 2.0
    point = (float(rng.uniform(lo, hi)), float(rng.uniform(lo, hi)))
    return point, float(rng.uniform(0.0, 2.0 * math.pi))


def _resolve_split(dataset, split: str) -> str:
    """``train`` stays; ``test`` falls back to ``val`` when the dataset has no test scenes."""
    if split != "test":
        if dataset.count(split) == 0:
            raise ValueError(f"{dataset.scenes_dir}: the dataset has no '{split}' scenes")
        return split
    for s in TEST_SPLITS:
        if dataset.count(s) > 0:
            if s != split:
                warnings.warn(f"{dataset.scenes_dir}: no test scenes; test sites come from the '{s}' split",
                              stacklevel=3)
            return s
    raise ValueError(f"{dataset.scenes_dir}: the dataset has neither test nor val scenes for test sites")


def make_sites(dataset, split: str = "train", n_sites: int | None = None, area: float = 3.0, seed: int = 0,
               central: float = 0.5, require_apex: bool = True) -> list[Site]:
    """Survey sites from the scenes of one split of a generated dataset.

    dataset: a :class:`pipelines.generate.dataset.Dataset` (a run's:
    ``Dataset(data_dir / run)``).
    split: "train" for training sites; "test" for test sites (the dataset's ``val`` split
    when it has no test scenes, with a warning); any other split name is taken as is.
    n_sites: how many sites (None: one per scene). Scenes are used in a seeded random order
    and reused, each time under a new axis, when n_sites exceeds their number.
    area: side A of the survey area (m). central: the pipe axis passes through a uniform
    random point of the central square of side ``central`` x A, at a uniform random angle in
    [0, 2 pi) (the angle also picks which side of the axis is the bank's positive side).
    require_apex: keep only scenes whose apex lies inside the time window at one frequency
    at least (elsewhere the pipe leaves no hyperbola at all and no episode can succeed).
    seed: seeds the scene order and the axes.
    """
    if not area > 0:
        raise ValueError(f"the survey area side must be positive (got {area})")
    if not 0 < central <= 1:
        raise ValueError(f"central must be in (0, 1] (got {central})")
    split = _resolve_split(dataset, split)
    frequencies = np.asarray(dataset.frequencies, dtype=np.float64)
    scenes: dict[int, dict] = {}
    for rec in dataset.records(split=split):
        sid = int(rec.scene["scene_id"])
        entry = scenes.setdefault(sid, {"scene": rec.scene, "dt": rec.dt, "banks": {}, "apex": {}, "in": {}})
        entry["banks"][rec.freq_index] = rec.bscan
        entry["apex"][rec.freq_index] = float(rec.truth["apex_sample"])
        entry["in"][rec.freq_index] = bool(rec.truth["in_window"])
    f = frequencies.size
    ids = []
    for sid in sorted(scenes):
        e = scenes[sid]
        if sorted(e["banks"]) != list(range(f)):
            raise ValueError(f"{dataset.scenes_dir}: scene {sid} lacks B-scans at some frequencies")
        if require_apex and not any(e["in"].values()):
            continue
        ids.append(sid)
    if not ids:
        raise ValueError(f"{dataset.scenes_dir}: no '{split}' scene has its apex inside the time window")
    rng = np.random.default_rng(seed)
    n = len(ids) if n_sites is None else int(n_sites)
    if n < 1:
        raise ValueError(f"n_sites must be at least 1 (got {n_sites})")
    order: list[int] = []
    while len(order) < n:
        order.extend(ids[i] for i in rng.permutation(len(ids)))
    sites = []
    for sid in order[:n]:
        e = scenes[sid]
        if "stack" not in e:  # one (F, n_traces, n_samples) array per scene, shared by its sites (read only)
            e["stack"] = np.stack([np.asarray(e["banks"][k], dtype=np.float32) for k in range(f)])
        banks = e["stack"]
        n_tr = banks.shape[1]
        line_length = float(e["scene"]["line_length"])
        x = -line_length / 2.0 + np.arange(n_tr) * line_length / (n_tr - 1)
        point, angle = _random_axis(rng, area, central)
        sites.append(Site(
            banks=banks, positions=x - float(e["scene"]["x_offset"]), dt=e["dt"],
            material=str(e["scene"]["material"]), area=area, axis_point=point, axis_angle=angle,
            apex_samples=[e["apex"][k] for k in range(f)], in_window=[e["in"][k] for k in range(f)],
            frequencies=frequencies, scene_id=sid, split=split, scene=dict(e["scene"]),
        ))
    return sites


def stage_sites(survey, dataset, split: str, n_sites: int | None = None) -> list[Site]:
    """The sites of ``split`` of ``dataset`` (a :class:`pipelines.generate.dataset.Dataset`)
    that the stages lay out with the ``[survey]`` section ``survey``
    (a :class:`pipelines.config.SurveyStageConfig`): train sites with ``n_train_sites`` and
    ``site_seed``, val / test sites with ``n_test_sites`` and ``site_seed + 1`` (a count of 0:
    one per scene); ``n_sites`` overrides the count. The "no test scenes: test sites come from
    val" warning is silenced (the stages say it in their outputs)."""
    train = split == "train"
    n = n_sites if n_sites is not None else (survey.n_train_sites if train else survey.n_test_sites)
    seed = survey.site_seed if train else survey.site_seed + 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return make_sites(dataset, split, n or None, survey.area, seed, central=survey.central)


def synthetic_site(material: str = "metal", area: float = 3.0, axis_point=(1.5, 1.5), axis_angle: float = 0.0,
                   n_traces: int = 41, spacing: float = 0.02, n_samples: int = 128, dt: float = 1e-10,
                   apex_sample: float = 40.0, curvature: float = 0.05, frequencies=(2e8, 4e8, 6e8),
                   wavelet_widths=(4.0, 3.0, 2.0), noise: float = 0.0, direct_wave: float = 0.0,
                   seed: int = 0) -> Site:
    """A site with hand-made banks: one clean Ricker hyperbola per frequency
    (:func:`pipelines.roi.synthetic.synthetic_hyperbola`), apex at the bank's centre trace,
    which lies on the axis (positions symmetric about 0, ``n_traces`` odd), for tests and
    demos that need no generated dataset. curvature: k of the hyperbola in (traces / sample)^2.
    """
    from pipelines.roi.synthetic import synthetic_hyperbola

    if n_traces % 2 != 1:
        raise ValueError(f"n_traces must be odd so that a bank trace lies on the axis (got {n_traces})")
    if len(wavelet_widths) != len(frequencies):
        raise ValueError("one wavelet width per frequency")
    centre = (n_traces - 1) // 2
    banks = [synthetic_hyperbola(n_traces, n_samples, centre, apex_sample, curvature, w, noise, seed + k,
                                 direct_wave=direct_wave)[0] for k, w in enumerate(wavelet_widths)]
    positions = (np.arange(n_traces) - centre) * spacing
    return Site(banks=np.stack(banks), positions=positions, dt=dt, material=material, area=area,
                axis_point=axis_point, axis_angle=axis_angle, apex_samples=[apex_sample] * len(frequencies),
                in_window=[apex_sample < n_samples] * len(frequencies), frequencies=frequencies,
                scene_id=-1, split="synthetic", scene={"material": material, "medium": "synthetic"})
