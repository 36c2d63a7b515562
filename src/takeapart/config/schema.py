"""The cell file's schema (pydantic) and its loader.

A bad file stops with a `ConfigError` that names the file, the field (as a dotted path such
as `robots[1].tool`) and what was expected. The schema holds plain numbers; `takeapart.world.
cell.Cell` turns them into poses and models.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from takeapart.errors import ConfigError

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[float], Field(min_length=2, max_length=2)]
Color = Annotated[list[float], Field(min_length=3, max_length=4)]

KNOWN_TOOLS = ("three_finger_gripper", "vacuum_gripper")
KNOWN_MODELS = ("ur10e",)


def _positive_size(cls, v: list[float]) -> list[float]:
    if any(x <= 0 for x in v):
        raise ValueError("every size must be > 0 (metres)")
    return v


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PoseSpec(_Strict):
    xyz: Vec3 = [0.0, 0.0, 0.0]
    rpy: Vec3 = [0.0, 0.0, 0.0]


class BoxSpec(_Strict):
    name: str
    center: Vec3
    size: Vec3
    color: Color = [0.6, 0.6, 0.6]
    # robots standing on this box: their base and shoulder links may touch it by design
    mount_for: list[str] = []

    _positive = field_validator("size")(_positive_size)


class EyeInHandSpec(_Strict):
    name: str
    mount: PoseSpec = PoseSpec()
    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)


class ObservationSpec(_Strict):
    """Where the eye-in-hand camera looks from. `frame: pack` gives the two points in the
    pack's frame (they follow the pack); `world` (the default) in the world frame."""

    camera_position: Vec3
    look_at: Vec3
    up: Vec3 = [0.0, 0.0, 1.0]
    frame: Literal["world", "pack"] = "world"


class RobotSpec(_Strict):
    name: str
    model: str = "ur10e"
    tool: str
    base: PoseSpec = PoseSpec()
    home: Annotated[list[float], Field(min_length=6, max_length=6)]
    camera: EyeInHandSpec | None = None
    observation: ObservationSpec | None = None

    @field_validator("tool")
    @classmethod
    def _tool(cls, v: str) -> str:
        if v not in KNOWN_TOOLS:
            raise ValueError(f"unknown tool '{v}', expected one of {', '.join(KNOWN_TOOLS)}")
        return v

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        if v not in KNOWN_MODELS:
            raise ValueError(
                f"unknown robot model '{v}', expected one of {', '.join(KNOWN_MODELS)}"
            )
        return v


class FixedCameraSpec(_Strict):
    name: str
    position: Vec3
    look_at: Vec3
    up: Vec3 = [0.0, 0.0, 1.0]
    width: int = Field(320, gt=0)
    height: int = Field(240, gt=0)
    rate_hz: float = Field(10.0, gt=0)


class TraySpec(_Strict):
    center: Vec3
    size: Vec3
    wall: float = Field(0.02, gt=0)
    floor: float = Field(0.01, gt=0)
    color: Color = [0.25, 0.27, 0.3]


class ComponentSpec(_Strict):
    id: str
    label: str
    center: Vec3
    size: Vec3
    yaw: float = 0.0
    enabled: bool = True
    color: Color = [0.7, 0.7, 0.7]

    _positive = field_validator("size")(_positive_size)


class PackPoseSpec(_Strict):
    """The pack frame in the world: a position and a turn about the vertical."""

    xyz: Vec3 = [0.0, 0.0, 0.0]
    yaw: float = 0.0


class PackSpec(_Strict):
    """The pack. With `pose`, the tray's centre and every component's centre and yaw are in
    the pack frame (world pose = pack pose * local pose); without it the two frames agree."""

    name: str = "pack"
    pose: PackPoseSpec = PackPoseSpec()
    tray: TraySpec
    components: list[ComponentSpec]

    @model_validator(mode="after")
    def _unique_ids(self) -> PackSpec:
        seen: set[str] = set()
        for c in self.components:
            if c.id in seen:
                raise ValueError(f"duplicate component id '{c.id}'")
            seen.add(c.id)
        return self


class DropoffSpec(_Strict):
    label: str
    center: Vec3
    size: Vec2
    yaw: float = 0.0  # the area's turn about the vertical (world frame)

    _positive = field_validator("size")(_positive_size)


class PerceptionSpec(_Strict):
    """How the cell's loop looks at the pack. `screw_pass`: after each wrist frame's
    detection, look again over every detected module for screw heads
    (`perception.screw_pass`); a pack with screws needs it, since the network itself does not
    find them at the wrist cameras' resolution. Off by default: it costs time on every scan."""

    screw_pass: bool = False


class PrecedenceSpec(_Strict):
    """An object-level relation, written by the cell's component ids: every part in `first`
    is taken out before any part in `then` (`tasks.cell_precedence`). Either side is an id or
    a list of ids."""

    first: Annotated[list[str], Field(min_length=1)]
    then: Annotated[list[str], Field(min_length=1)]

    @field_validator("first", "then", mode="before")
    @classmethod
    def _one_id(cls, v: object) -> object:
        return [v] if isinstance(v, str) else v


class CellSpec(_Strict):
    name: str = "cell"
    static: list[BoxSpec] = []
    robots: Annotated[list[RobotSpec], Field(min_length=1)]
    cameras: list[FixedCameraSpec] = []
    pack: PackSpec
    dropoffs: list[DropoffSpec] = []
    perception: PerceptionSpec = PerceptionSpec()
    precedence: list[PrecedenceSpec] = []

    @model_validator(mode="after")
    def _cross_checks(self) -> CellSpec:
        names = [r.name for r in self.robots]
        if len(set(names)) != len(names):
            raise ValueError(f"robot names must be unique, got {names}")
        for b in self.static:
            for r in b.mount_for:
                if r not in names:
                    raise ValueError(f"static box '{b.name}': mount_for names no robot '{r}'")
        labels = [d.label for d in self.dropoffs]
        if len(set(labels)) != len(labels):
            raise ValueError(f"one drop-off per class, got {labels}")
        return self


DEFAULT_CELL = Path(__file__).with_name("default_cell.yaml")


def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def parse_cell(data: object, source: str) -> CellSpec:
    """Validate already-parsed YAML data."""
    if not isinstance(data, dict):
        raise ConfigError(source, "(top level)", "expected a mapping with robots, pack, ...")
    try:
        spec = CellSpec.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = _loc(tuple(err["loc"]))
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "missing":
            msg = "required field is missing"
        elif err["type"] == "extra_forbidden":
            msg = "unknown field (check its spelling)"
        elif "input" in err and err["type"] not in ("value_error",):
            msg = f"{msg} (got {err['input']!r})"
        more = len(exc.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        raise ConfigError(source, field, msg) from None
    _check_precedence_ids(spec, source)
    return spec


def _check_precedence_ids(spec: CellSpec, source: str) -> None:
    """Every id of `precedence` names a component of the pack (enabled or not), and no
    relation puts a part before itself. What the lookup table and the schedule make of the
    relations is checked where they are known (`tasks.cell_precedence.check_cell_precedence`)."""
    ids = [c.id for c in spec.pack.components]
    for i, rel in enumerate(spec.precedence):
        for side, names in (("first", rel.first), ("then", rel.then)):
            for n in names:
                if n not in ids:
                    raise ConfigError(
                        source, f"precedence[{i}].{side}",
                        f"no component {n!r} in the pack (its ids: {', '.join(ids)})",
                    )  # fmt: skip
        both = sorted(set(rel.first) & set(rel.then))
        if both:
            raise ConfigError(
                source, f"precedence[{i}]",
                f"{', '.join(both)} in both 'first' and 'then': a part cannot come before itself",
            )  # fmt: skip


def load_cell_spec(path: str | Path | None = None) -> CellSpec:
    """Read and validate a cell file (the built-in cell when `path` is None)."""
    p = Path(path) if path is not None else DEFAULT_CELL
    source = str(p)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(source, "(file)", "no such file") from None
    except OSError as exc:
        raise ConfigError(source, "(file)", f"cannot be read: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(syntax)"
        raise ConfigError(
            source, where, f"not valid YAML: {getattr(exc, 'problem', exc)}"
        ) from None
    return parse_cell(data, source)
