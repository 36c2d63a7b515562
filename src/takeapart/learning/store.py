"""The model store: trained TP-GMMs saved, loaded and looked up by (robot, stage).

This is the paper's "TP-GMM server" (case study III: "the robots query the TP-GMM server,
which returns the appropriate model for the corresponding robot and stage"), as a folder of
files: `ModelStore(root).get(key, stage)`, `.put(...)`, `.list()`, `.find(keys, stage)`.

Keys. A model is stored under a key, either a robot's name (`r3`: a model trained for that
one robot of one cell) or `<arm model>.<tool>` (`ur10e.three_finger_gripper`: a model for every
arm of that model carrying that tool). The TP-GMMs are parameterised in the robot's base frame
(`takeapart.learning.frames`), so one trained for a UR10e with a given tool is valid for any
UR10e with that tool wherever its base stands. A robot of a cell looks its model up by
`lookup_keys(name, model, tool)`: its own name first, then `<model>.<tool>`; the search path
(`model_stores()`) is every folder in TAKEAPART_MODELS (os.pathsep-separated, set by
`--models DIR`), then the models shipped with the package. The shipped ones are
`ur10e.three_finger_gripper.{pick,place}` and `ur10e.vacuum_gripper.{pick,place}` (trained on
the built-in cell's r1 and r2, which carry those tools). `takeapart learn` stores each model
under the demonstrations' robot name, so a model trained on a new cell's robot
(`takeapart demos --config CELL --robot R ...`, `takeapart learn --demos ... --out DIR`) is
found first for that robot when the run is given `--models DIR`.

File format (JSON, UTF-8, one model per file, named `<key>.<stage>.tpgmm.json`; not pickle,
so a model file is safe to load, readable, and diffable when shipped in the package). JSON
floats are written with Python's shortest round-trip repr, so save -> load gives bit-identical
parameters and therefore identical reproductions.

    {
      "format": "takeapart.tpgmm",          magic string
      "version": 1,                          format version (this reader: 1)
      "robot": "ur10e.vacuum_gripper",       the lookup key (a robot name or model.tool)
      "stage": "pick",
      "components": K,
      "frames": ["start", "goal", "obstacle"],   P task frames, in storage order
      "dims": ["t", "x", "y", "z"],              D data dimensions (t is the phase in [0, 1])
      "weights": [K],                        priors pi_k (sum 1)
      "means": [K][P][D],                    frame-local means mu_k^(p)
      "covariances": [K][P][D][D],           frame-local covariances Sigma_k^(p) (SPD)
      "bic": {"chosen": K, "n_samples": N,
              "rows": [{"k", "bic", "log_likelihood", "n_parameters", "n_iter",
                        "converged"}, ...]},
      "training": {"n_demos", "n_samples", "duration_s_mean", "duration_s_min",
                   "duration_s_max", "init", "reg_covar", "time", "seed", "sources"},
      "goal_configurations": [n][6]          optional: each demonstration's final joint
                                             configuration (rad), where the demonstrations
                                             carried them (the learned goal branch)
    }

Loading checks everything a reproduction relies on; a missing, truncated, corrupt,
wrong-format, wrong-version or mismatched-dimension file raises `ModelFileError` (a
`UserError`) that names the file, the field and what was expected.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_json
from takeapart.learning.demos import NAME_PATTERN, STAGES
from takeapart.learning.gmm import GMM, BicRow, BicTable
from takeapart.learning.region import DEFAULT_QUANTILE, RegionQ
from takeapart.learning.tpgmm import TPGMM
from takeapart.learning.train import TrainingSummary

FORMAT = "takeapart.tpgmm"
FORMAT_VERSION = 1
SUFFIX = ".tpgmm.json"
MODELS_ENV = "TAKEAPART_MODELS"
# a robot name, or `<arm model>.<tool>`: one or two names joined by a dot
KEY_PATTERN = re.compile(rf"^{NAME_PATTERN.pattern[1:-1]}(\.{NAME_PATTERN.pattern[1:-1]})?$")


def lookup_keys(robot: str, model: str, tool: str) -> list[str]:
    """The keys a robot's model is looked up by, most specific first: its name, then
    `<arm model>.<tool>`."""
    return [robot, generic_key(model, tool)]


def generic_key(model: str, tool: str) -> str:
    """The key of a model for every `model` arm that carries `tool`."""
    return f"{model}.{tool}"


class ModelFileError(UserError):
    """A model file that cannot be used."""

    def __init__(self, source: str | os.PathLike[str], field: str, problem: str):
        self.source = str(source)
        self.field = field
        self.problem = problem
        super().__init__(f"{source}: {field}: {problem}")


@dataclass(frozen=True, eq=False)
class StoredModel:
    """A trained model with its key, BIC table and training summary."""

    robot: str
    stage: str
    model: TPGMM
    bic: BicTable
    training: TrainingSummary | None = None
    path: Path | None = None
    goal_q: np.ndarray | None = None  # (n_demos, 6) the demonstrations' final configurations

    @property
    def components(self) -> int:
        return self.model.n_components

    def reproduce(self, frames: Any) -> GMM:
        """The adapted GMM for new frames (poses (P, 4, 4) or name -> pose)."""
        return self.model.reproduce_poses(frames)

    def region(self, frames: Any, quantile: float = DEFAULT_QUANTILE, **kwargs: Any) -> RegionQ:
        """Q of the adapted model for new frames (see `RegionQ.from_gmm`)."""
        return RegionQ.from_gmm(self.reproduce(frames), quantile, **kwargs)


def _check_key(robot: str, stage: str) -> None:
    if not isinstance(robot, str) or not KEY_PATTERN.match(robot):
        raise UserError(
            f"robot {robot!r}: expected a robot name (letters, digits, '_' and '-') or "
            "<arm model>.<tool>"
        )
    if stage not in STAGES:
        raise UserError(f"stage {stage!r}: expected one of {'|'.join(STAGES)}")


def model_to_dict(stored: StoredModel) -> dict[str, Any]:
    m = stored.model
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "robot": stored.robot,
        "stage": stored.stage,
        "components": m.n_components,
        "frames": list(m.frame_names),
        "dims": list(m.dim_names),
        "weights": m.weights.tolist(),
        "means": m.means.tolist(),
        "covariances": m.covariances.tolist(),
        "bic": {
            "chosen": stored.bic.chosen,
            "n_samples": stored.bic.n_samples,
            "rows": [
                {
                    "k": r.k,
                    "bic": r.bic,
                    "log_likelihood": r.log_likelihood,
                    "n_parameters": r.n_parameters,
                    "n_iter": r.n_iter,
                    "converged": r.converged,
                }
                for r in stored.bic.rows
            ],
        },
        "training": None if stored.training is None else stored.training.to_dict(),
        **({} if stored.goal_q is None else {"goal_configurations": stored.goal_q.tolist()}),
    }


def save_model(path: str | os.PathLike[str], stored: StoredModel) -> Path:
    """Write one model file (atomically)."""
    _check_key(stored.robot, stored.stage)
    return atomic_write_json(path, model_to_dict(stored))


def _array(src: Path, d: dict, key: str, shape: tuple[int, ...]) -> np.ndarray:
    if key not in d:
        raise ModelFileError(src, key, "missing")
    try:
        a = np.asarray(d[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelFileError(src, key, "not a regular array of numbers") from None
    if a.shape != shape:
        raise ModelFileError(
            src, key, f"shape {a.shape}, expected {shape} from components, frames and dims"
        )
    if not np.all(np.isfinite(a)):
        raise ModelFileError(src, key, "contains NaN or infinite values")
    return a


def _names(src: Path, d: dict, key: str) -> tuple[str, ...]:
    v = d.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
        raise ModelFileError(src, key, f"expected a non-empty list of names, got {v!r}")
    return tuple(v)


def _int(src: Path, d: dict, key: str, lo: int = 0) -> int:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ModelFileError(src, key, f"expected an integer >= {lo}, got {v!r}")
    return v


def model_from_dict(d: Any, src: Path) -> StoredModel:
    """Validate and build a stored model from parsed JSON (errors name `src`)."""
    if not isinstance(d, dict):
        raise ModelFileError(src, "file", f"expected a JSON object, got {type(d).__name__}")
    if d.get("format") != FORMAT:
        raise ModelFileError(src, "format", f"expected '{FORMAT}', got {d.get('format')!r}")
    version = d.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise ModelFileError(src, "version", f"expected an integer, got {version!r}")
    if version != FORMAT_VERSION:
        raise ModelFileError(
            src, "version", f"format version {version}; this takeapart reads {FORMAT_VERSION}"
        )
    robot, stage = d.get("robot"), d.get("stage")
    if not isinstance(robot, str) or not KEY_PATTERN.match(robot):
        raise ModelFileError(
            src, "robot", f"expected a robot name or <arm model>.<tool>, got {robot!r}"
        )
    if stage not in STAGES:
        raise ModelFileError(src, "stage", f"expected one of {'|'.join(STAGES)}, got {stage!r}")
    k = _int(src, d, "components", 1)
    frames = _names(src, d, "frames")
    dims = _names(src, d, "dims")
    p, dd = len(frames), len(dims)
    weights = _array(src, d, "weights", (k,))
    if np.any(weights < 0) or not math.isclose(float(weights.sum()), 1.0, abs_tol=1e-6):
        raise ModelFileError(src, "weights", f"expected non-negative priors summing to 1, "
                             f"got sum {float(weights.sum())!r}")
    means = _array(src, d, "means", (k, p, dd))
    covs = _array(src, d, "covariances", (k, p, dd, dd))
    asym = np.abs(covs - np.swapaxes(covs, -1, -2)).max()
    if asym > 1e-9 * max(1.0, float(np.abs(covs).max())):
        raise ModelFileError(src, "covariances", f"not symmetric (max asymmetry {asym:.3g})")
    try:
        np.linalg.cholesky(covs)
    except np.linalg.LinAlgError:
        raise ModelFileError(src, "covariances", "not all positive definite") from None
    bic = _bic_from(src, d.get("bic"), k)
    training = None
    t = d.get("training")
    if t is not None:
        try:
            training = TrainingSummary.from_dict(t)
        except TypeError as exc:
            raise ModelFileError(src, "training", f"unexpected fields: {exc}") from None
    goal_q = None
    if "goal_configurations" in d:
        g = d["goal_configurations"]
        n = len(g) if isinstance(g, list) else -1
        if n < 1:
            raise ModelFileError(src, "goal_configurations",
                                 f"expected a non-empty list of joint configurations, got {g!r}")
        goal_q = _array(src, d, "goal_configurations", (n, 6))
    model = TPGMM(weights, means, covs, frames, dims)
    return StoredModel(robot, stage, model, bic, training, src, goal_q)


def _bic_from(src: Path, b: Any, k: int) -> BicTable:
    if not isinstance(b, dict) or not isinstance(b.get("rows"), list) or not b["rows"]:
        raise ModelFileError(src, "bic", "expected an object with a non-empty list 'rows'")
    rows = []
    for i, r in enumerate(b["rows"]):
        try:
            rows.append(BicRow(int(r["k"]), float(r["bic"]), float(r["log_likelihood"]),
                               int(r["n_parameters"]), int(r["n_iter"]), bool(r["converged"])))
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(src, f"bic.rows[{i}]", f"malformed row ({exc!r})") from None
    chosen = b.get("chosen")
    if chosen != k:
        raise ModelFileError(src, "bic.chosen", f"{chosen!r} differs from components = {k}")
    n = b.get("n_samples")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ModelFileError(src, "bic.n_samples", f"expected a positive integer, got {n!r}")
    try:
        return BicTable(tuple(rows), n, chosen)
    except ValueError as exc:
        raise ModelFileError(src, "bic", str(exc)) from None


def load_model(path: str | os.PathLike[str]) -> StoredModel:
    """Read and validate one model file."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(path, "file", "does not exist or is not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(path, "file", f"not readable as UTF-8 text: {exc}") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelFileError(
            path, "file", f"not valid JSON (truncated or corrupt?): {exc.msg} at line "
            f"{exc.lineno} column {exc.colno}"
        ) from None
    return model_from_dict(d, path)


@dataclass(frozen=True)
class ModelEntry:
    robot: str
    stage: str
    path: Path


@dataclass(frozen=True)
class ModelStore:
    """A folder of model files, looked up by (robot, stage)."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    def path_for(self, robot: str, stage: str) -> Path:
        _check_key(robot, stage)
        return self.root / f"{robot}.{stage}{SUFFIX}"

    def put(
        self,
        robot: str,
        stage: str,
        model: TPGMM,
        bic: BicTable,
        training: TrainingSummary | None = None,
        goal_q: np.ndarray | None = None,
    ) -> Path:
        """Save a model under (robot, stage), replacing any earlier one (with the
        demonstrations' final joint configurations `goal_q` (n, 6), where they carried
        them); returns its path."""
        path = self.path_for(robot, stage)
        gq = None if goal_q is None else np.asarray(goal_q, dtype=float).reshape(-1, 6)
        return save_model(path, StoredModel(robot, stage, model, bic, training, None, gq))

    def get(self, robot: str, stage: str) -> StoredModel:
        """The model for (robot, stage); a clear `UserError` when there is none or the file
        is unusable or holds another key."""
        path = self.path_for(robot, stage)
        if not path.is_file():
            have = ", ".join(f"{e.robot}/{e.stage}" for e in self._entries(strict=False))
            raise ModelFileError(
                path, "file", f"no model for robot '{robot}', stage '{stage}' in {self.root} "
                f"(it has: {have or 'none'})"
            )
        stored = load_model(path)
        if (stored.robot, stored.stage) != (robot, stage):
            raise ModelFileError(
                path, "robot/stage", f"file holds {stored.robot}/{stored.stage}, "
                f"expected {robot}/{stage} from its name"
            )
        return stored

    def list(self) -> list[ModelEntry]:
        """All models in the store, sorted by (robot, stage); unusable files raise."""
        return self._entries(strict=True)

    def _entries(self, strict: bool) -> list[ModelEntry]:
        if not self.root.is_dir():
            return []
        out = []
        for path in sorted(self.root.glob(f"*{SUFFIX}")):
            try:
                s = load_model(path)
            except ModelFileError:
                if strict:
                    raise
                continue
            out.append(ModelEntry(s.robot, s.stage, path))
        return sorted(out, key=lambda e: (e.robot, e.stage))


def packaged_store() -> ModelStore:
    """The models shipped with the package (`takeapart/data/models`)."""
    return ModelStore(Path(str(resources.files("takeapart"))) / "data" / "models")


def model_stores() -> list[ModelStore]:
    """The search path: each folder of TAKEAPART_MODELS (os.pathsep-separated; `--models`
    sets it for a command and the trial processes it starts), then the packaged store."""
    extra = [p for p in os.environ.get(MODELS_ENV, "").split(os.pathsep) if p]
    return [*(ModelStore(Path(p)) for p in extra), packaged_store()]


def find_model(
    stores: Sequence[ModelStore], keys: Sequence[str], stage: str
) -> tuple[ModelStore, str, Path] | None:
    """(store, key, file) of the first model found for `stage`: keys outer (a robot's own
    model before the generic one), stores inner (in search-path order)."""
    for key in keys:
        for store in stores:
            path = store.path_for(key, stage)
            if path.is_file():
                return store, key, path
    return None
