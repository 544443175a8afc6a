"""Site banks: a finished run's survey sites and perceptor packed into a small directory, so that
``gymnasium.make("acgpr/Survey-v0")`` works with no run directory (docs/design.md section 7).

``acgpr make-site-bank --run RUN`` (:func:`make_site_bank`) writes, into one directory:

- ``sites.npz``: the trace banks of a subset of the run's scenes, the train split's and the test
  split's (the val split's when the dataset has no test scenes, as the survey sites take them),
  at most ``max_scenes`` per split, balanced over material and fill, only scenes whose apex lies
  inside the record at one frequency at least (the others make no site). Traces are float16
  (``traces_<i>`` (F, n_traces, n_samples), exactly the dataset's values when it stores float16,
  else scaled by ``scale_<i>`` (F,)); ``index`` is a JSON string of each scene's SceneSpec fields,
  split, sample period and ground-truth apex per frequency; ``frequencies`` (F,). Loaded with
  ``allow_pickle=False``;
- ``classifier.npz`` (the trained MaterialCNN's state_dict, one float32 array ``w:<name>`` per
  tensor, no pickle) and ``classifier.json`` (the run's own: classes, crop planes and rows,
  network sizes, temperature, fusion tempering, the crops' detector);
- ``roi.json``: the run's calibrated RoI detector (the run's own file);
- ``survey.json``: the ``[survey]`` section the run's agents were trained with;
- ``card.md`` and ``bank.json`` (written last): the command that made the bank, the source run,
  its dataset's ``config_hash`` (the world the scenes were simulated in), the acgpr version and
  commit, counts per material and fill, file sizes and sha256 digests, and how to remake it.

:func:`load_site_bank` reads a bank (default: the one the package ships,
``pipelines/survey/bank/``), checking every file against ``bank.json``; :meth:`SiteBank.env`
builds the :class:`SurveyEnv` that :func:`pipelines.stages.upstream.survey_env` returns when
no run directory is given. The perceptor is rebuilt exactly as
:func:`~pipelines.stages.upstream.load_perception` builds a run's (the same readers of
``roi.json`` and ``classifier.json``, the same weights).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipelines.artefacts import ArtefactError, load_npz, package_versions, save_json, save_npz, sha256_of
from pipelines.config import SurveyConfig, SurveyStageConfig
from pipelines.generate.dataset import Dataset
from pipelines.layout import RunLayout
from pipelines.survey.perception import Perception
from pipelines.survey.sites import TEST_SPLITS, Site, make_sites

__all__ = ["FORMAT", "VERSION", "BANK_FILES", "BUILTIN", "SiteBank", "builtin_bank_path", "load_site_bank",
           "make_site_bank", "format_bank_summary"]

FORMAT = "acgpr-site-bank"
VERSION = 1
BANK_JSON = "bank.json"
CARD_MD = "card.md"
SITES_NPZ = "sites.npz"
CLASSIFIER_NPZ = "classifier.npz"
CLASSIFIER_JSON = "classifier.json"
ROI_JSON = "roi.json"
SURVEY_JSON = "survey.json"
#: the files ``bank.json`` vouches for (sha256 and size each)
BANK_FILES: tuple[str, ...] = (SITES_NPZ, CLASSIFIER_NPZ, CLASSIFIER_JSON, ROI_JSON, SURVEY_JSON, CARD_MD)
#: ``bank=`` value naming the package's own bank explicitly
BUILTIN = "builtin"
#: the splits a bank holds by default ("test": the test split, or val when there is none)
SPLITS: tuple[str, ...] = ("train", "test")
MAX_SCENES = 24


def builtin_bank_path() -> Path:
    """The directory of the bank the package ships (``pipelines/survey/bank/``)."""
    import pipelines.survey

    return Path(pipelines.survey.__file__).with_name("bank")


# --- making a bank ---------------------------------------------------------------------------

def _source_split(dataset: Dataset, split: str) -> str:
    """The dataset split a bank split comes from: "test" -> the first of TEST_SPLITS with scenes."""
    if split == "test":
        for s in TEST_SPLITS:
            if dataset.count(s) > 0:
                return s
        raise ArtefactError(f"{dataset.scenes_dir}: the dataset has neither test nor val scenes")
    if dataset.count(split) == 0:
        raise ArtefactError(f"{dataset.scenes_dir}: the dataset has no '{split}' scenes")
    return split


def _split_scenes(dataset: Dataset, split: str) -> dict[int, dict]:
    """scene_id -> {scene, dt, traces (F, n, s), apex (F,), in (F,)} of one dataset split."""
    f = len(dataset.frequencies)
    out: dict[int, dict] = {}
    for rec in dataset.records(split=split):
        e = out.setdefault(int(rec.scene["scene_id"]), {"scene": rec.scene, "dt": rec.dt, "b": {}, "a": {}, "i": {}})
        e["b"][rec.freq_index] = rec.bscan
        e["a"][rec.freq_index] = float(rec.truth["apex_sample"])
        e["i"][rec.freq_index] = bool(rec.truth["in_window"])
    for sid, e in out.items():
        if sorted(e["b"]) != list(range(f)):
            raise ArtefactError(f"{dataset.scenes_dir}: scene {sid} lacks B-scans at some frequencies")
        e["traces"] = np.stack([e["b"][k] for k in range(f)])
        e["apex"], e["in"] = [e["a"][k] for k in range(f)], [e["i"][k] for k in range(f)]
    return out


def _pick(scenes: dict[int, dict], max_scenes: int, seed: int) -> list[int]:
    """At most ``max_scenes`` scene ids with an apex in the record, round-robin over the
    (material, fill) groups, each group in a seeded order; sorted."""
    rng = np.random.default_rng(seed)
    groups: dict[tuple[str, str], list[int]] = {}
    for sid in sorted(scenes):
        if any(scenes[sid]["in"]):
            s = scenes[sid]["scene"]
            groups.setdefault((str(s.get("material")), str(s.get("fill", ""))), []).append(sid)
    queues = [list(np.asarray(ids)[rng.permutation(len(ids))]) for _, ids in sorted(groups.items())]
    picked: list[int] = []
    while len(picked) < max_scenes and any(queues):
        for q in queues:
            if q and len(picked) < max_scenes:
                picked.append(int(q.pop(0)))
    return sorted(picked)


def _pack_traces(traces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(float16 traces, float32 scale per frequency): the values themselves when float16 holds
    them exactly (a float16 dataset), else each frequency scaled to a peak of 1."""
    t = np.asarray(traces, dtype=np.float32)
    half = t.astype(np.float16)
    if np.array_equal(half.astype(np.float32), t):
        return half, np.ones(t.shape[0], dtype=np.float32)
    peak = np.abs(t).reshape(t.shape[0], -1).max(axis=1).astype(np.float32)
    peak[peak == 0] = 1.0
    return (t / peak[:, None, None]).astype(np.float16), peak


def _run_survey(run_dir: Path, dataset: Dataset) -> tuple[dict, str]:
    """The ``[survey]`` section the run's agents trained with (its headline DQN run's manifest;
    else the dataset manifest's, the run's config when generate ran) and where it was read."""
    survey = dict(dataset.config.get("survey") or {})
    agent = RunLayout(run_dir).agent_run("dqn", str(survey.get("reward", "gain")), "decay") / "manifest.json"
    if agent.exists():
        try:
            recorded = json.loads(agent.read_text())["config"]["survey"]
            return dict(recorded), str(agent.relative_to(run_dir))
        except (OSError, ValueError, KeyError, TypeError):
            pass
    if not survey:
        raise ArtefactError(f"{dataset.scenes_dir / 'manifest.json'}: records no [survey] section")
    return survey, "scenes/manifest.json"


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).parent)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _check_out_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ArtefactError(f"{out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not (out / BANK_JSON).exists():
        raise ArtefactError(f"{out}: a non-empty directory that holds no site bank; choose another --out")


def _counts(scenes: list[dict]) -> dict:
    per = {"material": {}, "fill": {}, "material_fill": {}}
    for s in scenes:
        m, f = str(s.get("material")), str(s.get("fill", ""))
        for key, value in (("material", m), ("fill", f), ("material_fill", f"{m}/{f}")):
            per[key][value] = per[key].get(value, 0) + 1
    return {k: dict(sorted(v.items())) for k, v in per.items()}


def make_site_bank(run_dir: str | Path, out: str | Path, splits=SPLITS, max_scenes: int = MAX_SCENES,
                   seed: int = 0, command: str = "acgpr make-site-bank") -> dict:
    """Pack the finished run ``run_dir`` into the bank directory ``out`` (module doc): the
    scenes of ``splits`` ("train", "test"; at most ``max_scenes`` each, picked with ``seed``),
    the run's classifier, RoI detector and survey section. ``command`` is recorded as the
    command that made it. Returns ``bank.json``'s dict. ArtefactError when the run lacks a
    stage or ``out`` is a directory of something else."""
    from pipelines.stages.build_roi import load_roi_detector
    from pipelines.stages.train_classifier import load_classifier

    run_dir, out = Path(run_dir), Path(out)
    if int(max_scenes) < 1:
        raise ArtefactError(f"max_scenes must be at least 1 (got {max_scenes})")
    dataset = Dataset(run_dir)
    layout = RunLayout(run_dir)
    load_roi_detector(run_dir, dataset_sha256=dataset.manifest_sha256)
    model, meta = load_classifier(run_dir)
    if meta.get("dataset_manifest_sha256") not in (None, dataset.manifest_sha256):
        raise ArtefactError(f"{layout.classifier_meta}: trained on another dataset; run `acgpr train-classifier "
                            f"--run {run_dir.name} --force`")
    survey, survey_from = _run_survey(run_dir, dataset)
    SurveyStageConfig.from_dict(survey)  # refuse a section this acgpr cannot read now, not at load time
    _check_out_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    index, arrays, split_facts = [], {}, {}
    for split in dict.fromkeys(splits):
        source = _source_split(dataset, split)
        scenes = _split_scenes(dataset, source)
        picked = _pick(scenes, int(max_scenes), seed)
        if not picked:
            raise ArtefactError(f"{dataset.scenes_dir}: no '{source}' scene has its apex inside the time window")
        for sid in picked:
            e = scenes[sid]
            arrays[f"traces_{len(index)}"], arrays[f"scale_{len(index)}"] = _pack_traces(e["traces"])
            index.append({"split": source, "scene": e["scene"], "dt": e["dt"], "apex_samples": e["apex"],
                          "in_window": e["in"]})
        split_facts[split] = {"source_split": source, "scenes": len(picked), "of": len(scenes),
                              "scene_ids": picked, **_counts([scenes[s]["scene"] for s in picked])}
    save_npz(out / SITES_NPZ, compress=True, index=np.str_(json.dumps(index)),
             frequencies=np.asarray(dataset.frequencies, dtype=np.float64), **arrays)
    save_npz(out / CLASSIFIER_NPZ, compress=True,
             **{f"w:{k}": v.detach().cpu().numpy() for k, v in model.state_dict().items()})
    shutil.copyfile(layout.classifier_meta, out / CLASSIFIER_JSON)
    shutil.copyfile(layout.roi_json, out / ROI_JSON)
    save_json(out / SURVEY_JSON, survey)
    facts = _bank_facts(run_dir, dataset, split_facts, survey_from, command, out, max_scenes, seed)
    (out / CARD_MD).write_text(bank_card(facts))
    facts["files"] = {name: {"bytes": (out / name).stat().st_size, "sha256": sha256_of(out / name)}
                      for name in BANK_FILES}
    save_json(out / BANK_JSON, facts)
    return facts


def _bank_facts(run_dir: Path, dataset: Dataset, split_facts: dict, survey_from: str, command: str, out: Path,
                max_scenes: int, seed: int) -> dict:
    """``bank.json`` but its ``files`` entry."""
    preset = str(dataset.config.get("preset", "?"))
    g = dataset.config.get("generate", {})
    return {
        "format": FORMAT, "version": VERSION,
        "made_by": {"command": command, "acgpr": package_versions().get("acgpr", "?"), "commit": _git_commit(),
                    "written": time.strftime("%Y-%m-%d %H:%M:%S"), "max_scenes": int(max_scenes), "seed": int(seed)},
        "source": {"run": run_dir.name, "run_dir": str(run_dir), "preset": preset,
                   "dataset_config_hash": dataset.config_hash, "dataset_manifest_sha256": dataset.manifest_sha256,
                   "roi_sha256": sha256_of(RunLayout(run_dir).roi_json),
                   "classifier_sha256": sha256_of(RunLayout(run_dir).classifier_model),
                   "survey_from": survey_from, "scenes": int(dataset.count())},
        "traces": {"dtype": "float16", "frequencies": [float(v) for v in dataset.frequencies],
                   "n_samples": g.get("n_samples"), "time_window": g.get("time_window"),
                   "store_dtype": g.get("store_dtype")},
        "splits": split_facts,
        "remake": (f"`acgpr run --preset {preset} --data-dir {run_dir.parent} --run {run_dir.name}` (or the same "
                   f"run's stages), then `{command}`"),
    }


def bank_card(facts: dict) -> str:
    """``card.md``: how the bank was made and what it holds (the sizes are in ``bank.json``)."""
    src, made = facts["source"], facts["made_by"]
    lines = [f"# acgpr site bank ({src['preset']} preset run '{src['run']}')", "",
             "Survey sites and the perceptor for `gymnasium.make(\"acgpr/Survey-v0\")` without a run directory "
             "(docs/design.md section 7).", "",
             "## Made by", "",
             f"`{made['command']}`", "",
             f"acgpr {made['acgpr']} (commit {made['commit']}), {made['written']}; from the run `{src['run_dir']}` "
             f"({src['scenes']} scenes).", "",
             f"World: the dataset's generate config hash `{src['dataset_config_hash']}` "
             f"(preset `{src['preset']}`).", "",
             "## Remake", "",
             f"When the world changes (another config hash for the preset), remake it: {facts['remake']}.", "",
             "## Contents", ""]
    for split, s in facts["splits"].items():
        mats = ", ".join(f"{k} {v}" for k, v in s["material"].items())
        fills = ", ".join(f"{k} {v}" for k, v in s["fill"].items())
        lines.append(f"- {split} sites: {s['scenes']} of the {s['of']} scenes of the `{s['source_split']}` split "
                     f"(materials: {mats}; fills: {fills})")
    t = facts["traces"]
    lines += [f"- traces: float16, {len(t['frequencies'])} frequencies "
              f"({', '.join(f'{v / 1e6:g} MHz' for v in t['frequencies'])}), {t['n_samples']} samples",
              "- classifier: the run's MaterialCNN (`classifier.npz`, float32 state_dict) and `classifier.json`",
              "- RoI detector: the run's calibrated `roi.json`; survey config: `survey.json` "
              f"(from the run's {src['survey_from']})", ""]
    return "\n".join(lines)


# --- reading a bank ----------------------------------------------------------------------------

class _BankRecord:
    """One B-scan of a bank scene, as :func:`pipelines.survey.sites.make_sites` reads records."""

    __slots__ = ("scene", "dt", "freq_index", "bscan", "truth")

    def __init__(self, scene, dt, freq_index, bscan, truth):
        self.scene, self.dt, self.freq_index, self.bscan, self.truth = scene, dt, freq_index, bscan, truth


@dataclass
class _BankScenes:
    """A bank's scenes with the reading side of a :class:`Dataset` that
    :func:`~pipelines.survey.sites.make_sites` uses (``count``, ``records``, ``frequencies``)."""

    scenes_dir: Path
    frequencies: list[float]
    scenes: list[dict] = field(default_factory=list)

    def count(self, split: str | None = None) -> int:
        return sum(1 for s in self.scenes if split is None or s["split"] == split)

    def records(self, split: str | None = None):
        for s in self.scenes:
            if split is None or s["split"] == split:
                for k in range(len(self.frequencies)):
                    yield _BankRecord(s["scene"], s["dt"], k, s["traces"][k],
                                      {"apex_sample": s["apex_samples"][k], "in_window": s["in_window"][k]})


@dataclass
class SiteBank:
    """A loaded bank (:func:`load_site_bank`): ``facts`` (``bank.json``), the scenes, the
    ``[survey]`` section, the perceptor's parts."""

    path: Path
    facts: dict
    survey: SurveyStageConfig
    scenes: _BankScenes
    detector: object
    a: float
    b: float
    model: object
    classifier_meta: dict

    @property
    def config_hash(self) -> str:
        """The generate config hash of the world the bank's scenes were simulated in."""
        return str(self.facts["source"]["dataset_config_hash"])

    @property
    def splits(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(s["split"] for s in self.scenes.scenes))

    def perception(self, device: str = "cpu", threads: int | None = 1, calibrated: bool = True) -> Perception:
        """The run's perceptor, as :func:`~pipelines.stages.upstream.load_perception` builds it."""
        return Perception.of_classifier(self.detector, self.a, self.b, self.model, self.classifier_meta, device,
                                        threads, calibrated)

    def env_config(self, config: SurveyConfig | dict | None = None) -> SurveyConfig:
        """The environment config: the bank's ``[survey]`` section (what the run's agents trained
        on), with the fields of a dict ``config`` replaced; a SurveyConfig as it is."""
        if isinstance(config, SurveyStageConfig):
            return config.env_config()
        if isinstance(config, SurveyConfig):
            return config
        return SurveyConfig.from_dict({**self.survey.env_config().to_dict(), **(config or {})})

    def sites(self, split: str = "train", n_sites: int | None = None, seed: int = 0, area: float = 3.0,
              central: float = 0.5) -> list[Site]:
        """Sites of the bank's ``split`` scenes ("train"; "test" is the test scenes, or val's when
        the run had none), laid out as :func:`~pipelines.stages.upstream.make_survey_env` lays out
        a run's."""
        if split not in self.splits and not (split == "test" and "val" in self.splits):
            raise ArtefactError(f"{self.path / SITES_NPZ}: the bank holds no '{split}' scenes (it holds "
                                f"{', '.join(self.splits)}); {self.remake_hint}")
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*test sites come from.*")
            return make_sites(self.scenes, split, n_sites, area, seed, central=central)

    def env(self, split: str = "train", config: SurveyConfig | dict | None = None,
            perception: Perception | str | None = None, n_sites: int | None = None, seed: int = 0,
            render_mode: str | None = None, sites: list[Site] | None = None):
        """A :class:`SurveyEnv` over the bank's sites with its perceptor (either replaced when given)."""
        from pipelines.survey.env import SurveyEnv

        cfg = self.env_config(config)
        if sites is None:
            sites = self.sites(split, n_sites, seed, cfg.area, cfg.central)
        if perception is None:
            perception = self.perception(calibrated=cfg.calibrated_perception)
        return SurveyEnv(sites=sites, config=cfg, perception=perception, render_mode=render_mode)

    @property
    def remake_hint(self) -> str:
        return _remake_hint(self.path, self.facts)


def _remake_hint(path: Path, facts: dict | None) -> str:
    how = (facts or {}).get("remake") if isinstance(facts, dict) else None
    return f"remake the bank: {how}" if how else (
        f"remake the bank with `acgpr make-site-bank --run RUN --out {path}` from a finished run")


def _read_facts(path: Path) -> dict:
    if not path.is_dir():
        raise ArtefactError(f"{path}: no site bank there (not a directory); make one with "
                            f"`acgpr make-site-bank --run RUN --out {path}`")
    bank_json = path / BANK_JSON
    if not bank_json.is_file():
        raise ArtefactError(f"{bank_json}: missing, so {path} is not a site bank; {_remake_hint(path, None)}")
    try:
        facts = json.loads(bank_json.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ArtefactError(f"{bank_json}: not a readable bank.json ({exc}); {_remake_hint(path, None)}") from None
    if not isinstance(facts, dict) or facts.get("format") != FORMAT:
        raise ArtefactError(f"{bank_json}: not an acgpr site bank (format {facts.get('format') if isinstance(facts, dict) else None!r}); "
                            f"{_remake_hint(path, None)}")
    if facts.get("version") != VERSION:
        raise ArtefactError(f"{bank_json}: site bank version {facts.get('version')!r}, this acgpr reads {VERSION}; "
                            f"{_remake_hint(path, facts)}")
    for name in BANK_FILES:
        f, rec = path / name, facts.get("files", {}).get(name)
        if not f.is_file():
            raise ArtefactError(f"{f}: missing from the site bank; {_remake_hint(path, facts)}")
        if not isinstance(rec, dict) or rec.get("sha256") != sha256_of(f):
            raise ArtefactError(f"{f}: does not match {BANK_JSON} (changed or damaged after the bank was made); "
                                f"{_remake_hint(path, facts)}")
    return facts


def _npz(path: Path, facts: dict, required: tuple[str, ...] = ()) -> dict:
    """``load_npz`` (no pickles) with the remake hint added to its error."""
    try:
        return load_npz(path, required)
    except ArtefactError as exc:
        raise ArtefactError(f"{exc}; {_remake_hint(path.parent, facts)}") from None


def _read_scenes(path: Path, facts: dict) -> _BankScenes:
    f = path / SITES_NPZ
    data = _npz(f, facts, ("index", "frequencies"))
    try:
        index = json.loads(str(data["index"]))
        freqs = [float(v) for v in np.asarray(data["frequencies"]).reshape(-1)]
        scenes = []
        for i, s in enumerate(index):
            traces = data[f"traces_{i}"].astype(np.float32) * data[f"scale_{i}"].astype(np.float32)[:, None, None]
            if traces.ndim != 3 or traces.shape[0] != len(freqs) or not np.all(np.isfinite(traces)):
                raise ValueError(f"traces_{i} has shape {traces.shape} or non-finite values")
            scenes.append({"split": str(s["split"]), "scene": dict(s["scene"]), "dt": float(s["dt"]),
                           "apex_samples": [float(v) for v in s["apex_samples"]],
                           "in_window": [bool(v) for v in s["in_window"]], "traces": traces})
    except (KeyError, ValueError, TypeError) as exc:
        raise ArtefactError(f"{f}: ill-formed site bank scenes ({exc}); {_remake_hint(path, facts)}") from None
    if not scenes:
        raise ArtefactError(f"{f}: the site bank holds no scenes; {_remake_hint(path, facts)}")
    return _BankScenes(f, freqs, scenes)


def _read_classifier(path: Path, facts: dict):
    import torch

    from pipelines.stages.train_classifier import classifier_from_state, read_classifier_meta

    redo = _remake_hint(path, facts)
    meta = read_classifier_meta(path / CLASSIFIER_JSON)
    weights = _npz(path / CLASSIFIER_NPZ, facts)
    if not weights or not all(k.startswith("w:") and v.dtype.kind in "fiu" for k, v in weights.items()):
        raise ArtefactError(f"{path / CLASSIFIER_NPZ}: not a classifier state_dict (arrays 'w:<name>'); {redo}")
    state = {k[2:]: torch.from_numpy(np.ascontiguousarray(v)) for k, v in weights.items()}
    return classifier_from_state(state, meta, path / CLASSIFIER_NPZ, path / CLASSIFIER_JSON, redo), meta


def load_site_bank(path: str | Path | None = None) -> SiteBank:
    """The site bank at ``path`` (None or "builtin": the package's own, ``pipelines/survey/bank/``);
    ArtefactError naming the file when one is missing, damaged (its sha256 differs from
    ``bank.json``'s), corrupt or ill-formed, with how to remake the bank."""
    from pipelines.stages.build_roi import read_roi_file

    p = builtin_bank_path() if path is None or str(path) == BUILTIN else Path(path)
    facts = _read_facts(p)
    scenes = _read_scenes(p, facts)
    model, meta = _read_classifier(p, facts)
    detector, a, b, _ = read_roi_file(p / ROI_JSON, _remake_hint(p, facts))
    try:
        survey = SurveyStageConfig.from_dict(json.loads((p / SURVEY_JSON).read_text()))
    except (OSError, ValueError, TypeError) as exc:
        raise ArtefactError(f"{p / SURVEY_JSON}: not a survey section this acgpr reads ({exc}); "
                            f"{_remake_hint(p, facts)}") from None
    return SiteBank(p, facts, survey, scenes, detector, a, b, model, meta)


def check_world(bank: SiteBank, config_hash: str | None, explicit_builtin: bool) -> None:
    """Refuse (ArtefactError) a bank whose world (generate config hash) is not ``config_hash``
    (a full hash or a prefix of 8 or more characters); only warn for the built-in bank asked for
    by name (``bank="builtin"``). Nothing is checked without a ``config_hash``."""
    if config_hash is None:
        return
    want = str(config_hash).strip().lower()
    if len(want) < 8:
        raise ValueError(f"config_hash must be a generate config hash or a prefix of 8+ characters (got {config_hash!r})")
    if bank.config_hash.startswith(want):
        return
    msg = (f"{bank.path}: a site bank of the world with generate config hash {bank.config_hash[:12]}, not the "
           f"requested {want[:12]}; {bank.remake_hint}")
    if explicit_builtin:
        warnings.warn(msg, UserWarning, stacklevel=3)
        return
    raise ArtefactError(msg)


def format_bank_summary(facts: dict, out: Path) -> str:
    """A few lines for the terminal."""
    total = sum(v["bytes"] for v in facts["files"].values()) + (out / BANK_JSON).stat().st_size
    lines = [f"site bank: {out} ({total / 1e6:.2f} MB; world {facts['source']['dataset_config_hash'][:12]}, "
             f"{facts['source']['preset']} preset run '{facts['source']['run']}')"]
    for split, s in facts["splits"].items():
        lines.append(f"  {split}: {s['scenes']} scenes of the {s['source_split']} split ("
                     + ", ".join(f"{k} {v}" for k, v in s["material"].items()) + ")")
    lines += [f"  {name}: {v['bytes'] / 1e3:.1f} kB" for name, v in facts["files"].items()]
    return "\n".join(lines)

