"""The design space of a data set: which ``highfid.Params`` fields vary, and over what.

A space is a list of design parameters (each a ``Params`` field with its unit, nominal,
bounds, scale and a line of description) plus *derived* parameters set from a design
parameter by a fixed factor (``motor_breakaway_torque = 1.667 * motor_coulomb_torque``, so
that a friction pair stays consistent). Every other field keeps its ``Params.nominal()``
value. Values are in the unit of the ``Params`` field (SI unless the name says
``_rpm``/``_psi``; angles in rad).

The default space ships as ``dataset/space.toml``; copy it, edit it and pass it with
``hst dataset generate --space FILE``. ``DesignSpace.load`` validates a file and names
any bad entry.
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from highfid import params as hp

SCALES = ("linear", "log")
KINDS = ("design", "operating", "fluid")
"""What a design parameter is: a design choice (``design``), an operating condition of
the scenarios (``operating``: pump speed, load pressure) or a property of the oil
(``fluid``). A robust-design search moves design choices only unless told otherwise
(``hst robust --vary``)."""
DEFAULT_SPACE = "space.toml"
_PARAM_KEYS = {"name", "unit", "nominal", "lo", "hi", "scale", "description", "kind"}


def default_kind(name: str) -> str:
    """The kind of a parameter a space file does not state: its section of the
    parameter table (``highfid.specs.GROUPS``): the operating point is ``operating``, the
    fluid ``fluid``, everything else ``design``.

    >>> default_kind("pump_speed_rpm"), default_kind("viscosity"), default_kind("notch_length")
    ('operating', 'fluid', 'design')
    """
    group = hp.group_of(name)
    return {"operating_point": "operating", "fluid": "fluid"}.get(group, "design")
_DERIVED_KEYS = {"name", "source", "factor", "description"}


@dataclass(frozen=True)
class Parameter:
    """One design parameter: a ``Params`` field sampled over [lo, hi] on ``scale``."""

    name: str
    unit: str
    nominal: float
    lo: float
    hi: float
    scale: str
    description: str
    kind: str = "design"

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map unit-cube coordinates u in [0, 1] to values in [lo, hi]."""
        u = np.asarray(u, dtype=float)
        if self.scale == "log":
            a, b = math.log(self.lo), math.log(self.hi)
            return np.clip(np.exp(a + u * (b - a)), self.lo, self.hi)
        return np.clip(self.lo + u * (self.hi - self.lo), self.lo, self.hi)

    def to_unit(self, v: np.ndarray) -> np.ndarray:
        """Inverse of ``from_unit``: values in [lo, hi] to [0, 1]."""
        v = np.asarray(v, dtype=float)
        if self.scale == "log":
            a, b = math.log(self.lo), math.log(self.hi)
            return (np.log(v) - a) / (b - a)
        return (v - self.lo) / (self.hi - self.lo)


@dataclass(frozen=True)
class Derived:
    """A ``Params`` field set to ``factor`` times a design parameter (``source``)."""

    name: str
    source: str
    factor: float
    description: str


@dataclass(frozen=True)
class BaseDesign:
    """The design a space is drawn around (``base = "FILE.toml"``, a design file of
    ``highfid.design_file``): where it came from, its name and every field's value."""

    source: str
    name: str
    values: tuple[tuple[str, float], ...]

    def as_dict(self) -> dict[str, float]:
        return dict(self.values)

    @property
    def sha256(self) -> str:
        from highfid.design_file import digest
        return digest(self.as_dict())

    def record(self) -> dict:
        """What a manifest keeps of it (beside the values in ``base_params``)."""
        return {"source": self.source, "name": self.name, "sha256": self.sha256}

    @classmethod
    def load(cls, path: Path, where: str) -> "BaseDesign":
        from highfid import design_file
        try:
            prm = hp.Params.from_toml(path)
            _, meta, _ = design_file.read(path)
        except ValueError as exc:
            raise ValueError(f"{where}: base = {str(path)!r}: {exc}") from None
        return cls(str(path), str(meta.get("name", path.stem)),
                   tuple((n, float(getattr(prm, n))) for n in hp.NAMES))


@dataclass(frozen=True)
class DesignSpace:
    """Design parameters, derived parameters, the base design every other field keeps
    (``None``: the calibrated nominal), and where the definition came from."""

    parameters: tuple[Parameter, ...]
    derived: tuple[Derived, ...] = ()
    name: str = "custom"
    source: str = "<dict>"
    base: BaseDesign | None = None

    # --- construction -------------------------------------------------------------
    @classmethod
    def default(cls) -> "DesignSpace":
        """The shipped default space (``dataset/space.toml``)."""
        text = Path(__file__).with_name(DEFAULT_SPACE).read_text()
        return cls.from_dict(tomllib.loads(text), source=f"dataset/{DEFAULT_SPACE}")

    @classmethod
    def load(cls, path: str | Path | None = None) -> "DesignSpace":
        """A space from a TOML file (the default space when ``path`` is None)."""
        if path is None:
            return cls.default()
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise ValueError(f"design space file {str(p)!r}: cannot read it ({exc.strerror})") \
                from None
        except UnicodeDecodeError:
            raise ValueError(f"design space file {str(p)!r}: not a text file") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"design space file {str(p)!r}: not valid TOML ({exc})") from None
        return cls.from_dict(data, source=str(p), relative_to=p.parent)

    @classmethod
    def from_manifest(cls, manifest: dict, source: str = "manifest") -> "DesignSpace":
        """The space recorded in a data set's manifest (``space``, ``derived`` and, for a
        space drawn around a design file, ``base_design`` with the pinned ``base_params``)."""
        space = cls.from_dict({"name": manifest.get("space_name", "custom"),
                               "parameter": manifest["space"],
                               "derived": manifest.get("derived", [])}, source=source,
                              base=_pinned_base(manifest))
        return space

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>", relative_to: Path | None = None,
                  base: BaseDesign | None = None) -> "DesignSpace":
        """Build and validate a space from the TOML layout (or a manifest's ``space``);
        ``base = "FILE.toml"`` names the base design (relative to ``relative_to``)."""
        where = f"design space {source}"
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a table, got {type(data).__name__}")
        unknown = set(data) - {"name", "parameter", "derived", "base"}
        if unknown:
            raise ValueError(f"{where}: unknown top-level key(s) {sorted(unknown)} "
                             "(allowed: name, base, parameter, derived)")
        if "base" in data:
            path = data["base"]
            if not isinstance(path, str) or not path.strip():
                raise ValueError(f"{where}: base = {path!r} must be a design file's path")
            path = Path(path).expanduser()
            path = path if path.is_absolute() else (relative_to or Path.cwd()) / path
            base = BaseDesign.load(path.resolve(), where)
        raw_params = data.get("parameter", [])
        raw_derived = data.get("derived", [])
        if not isinstance(raw_params, list) or not raw_params:
            raise ValueError(f"{where}: needs at least one [[parameter]] entry")
        if not isinstance(raw_derived, list):
            raise ValueError(f"{where}: 'derived' must be a list of [[derived]] entries")
        values = base.as_dict() if base is not None else None
        params = tuple(_parse_parameter(e, i, where, values) for i, e in enumerate(raw_params))
        derived = tuple(_parse_derived(e, i, where, values) for i, e in enumerate(raw_derived))
        space = cls(params, derived, name=str(data.get("name", "custom")), source=source,
                    base=base)
        space.validate()
        return space

    # --- checks -------------------------------------------------------------------
    def validate(self) -> None:
        """Cross-entry checks: duplicates, derived sources, consistency of the corners."""
        where = f"design space {self.source}"
        seen: set[str] = set()
        for p in self.parameters:
            if p.name in seen:
                raise ValueError(f"{where}: parameter {p.name!r} is listed twice")
            seen.add(p.name)
        names = set(self.names)
        for i, d in enumerate(self.derived):
            tag = f"{where}: derived[{i}] {d.name!r}"
            if d.name in seen:
                raise ValueError(f"{tag} is already a design parameter or derived twice")
            seen.add(d.name)
            if d.source not in names:
                raise ValueError(f"{tag}: source {d.source!r} is not a design parameter "
                                 f"(choices: {', '.join(self.names)})")
            src = self.parameter(d.source)
            s = hp.spec(d.name)
            for label, v in (("lo", src.lo), ("hi", src.hi)):
                val = d.factor * v
                if not s.lo <= val <= s.hi:
                    raise ValueError(f"{tag} = {d.factor:g} * {d.source} = {val:g} {s.unit} "
                                     f"at the source's {label} bound is outside the model's "
                                     f"range [{s.lo:g}, {s.hi:g}] {s.unit}")
        # relations between fields (friction pairs, valve-plate geometry) at the
        # nominal design and at the lo and hi corners
        for label, u in (("nominal", None), ("lo corner", 0.0), ("hi corner", 1.0)):
            values = ({p.name: p.nominal for p in self.parameters} if u is None
                      else {p.name: float(p.from_unit(u)) for p in self.parameters})
            try:
                self.params_for(values)
            except ValueError as exc:
                raise ValueError(f"{where}: at the {label} of the space: {exc}") from None

    # --- mapping ------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def d(self) -> int:
        return len(self.parameters)

    def parameter(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise ValueError(f"{name!r} is not a parameter of design space {self.source} "
                         f"(choices: {', '.join(self.names)})")

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Unit-cube points (n, d) to design values (n, d)."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        return np.column_stack([p.from_unit(u[:, j]) for j, p in enumerate(self.parameters)])

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        """Design values (n, d) to unit-cube points (n, d)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        return np.column_stack([p.to_unit(x[:, j]) for j, p in enumerate(self.parameters)])

    def changes_for(self, values: dict) -> dict[str, float]:
        """The ``Params.replace`` changes of one design: its values plus derived ones."""
        ch = {n: float(values[n]) for n in self.names}
        for d in self.derived:
            ch[d.name] = d.factor * ch[d.source]
        return ch

    def base_params(self) -> "hp.Params":
        """The design every field outside the space keeps: the base design file's, else
        the calibrated nominal."""
        return hp.Params(self.base.as_dict()) if self.base is not None else hp.Params.nominal()

    def params_for(self, values: dict, base: "hp.Params | None" = None) -> "hp.Params":
        """The validated ``Params`` of one design (on ``base``, default the space's)."""
        base = base if base is not None else self.base_params()
        return base.replace(**self.changes_for(values))

    # --- serialisation ------------------------------------------------------------
    def parameters_list(self) -> list[dict]:
        """The manifest's ``space``: list of {name, unit, nominal, lo, hi, scale, description}."""
        return [asdict(p) for p in self.parameters]

    def derived_list(self) -> list[dict]:
        return [asdict(d) for d in self.derived]

    def to_dict(self) -> dict:
        """The TOML layout (``from_dict`` reads it back)."""
        out = {"name": self.name, "parameter": self.parameters_list(),
               "derived": self.derived_list()}
        if self.base is not None:
            out["base"] = self.base.source
        return out

    @property
    def hash(self) -> str:
        """SHA-256 (16 hex) of what decides the designs and the model inputs: the
        parameters' names, units, bounds and scales and the derived rules (not the
        nominals, descriptions or name)."""
        key = {"parameters": [[p.name, p.unit, repr(float(p.lo)), repr(float(p.hi)), p.scale]
                              for p in self.parameters],
               "derived": [[d.name, d.source, repr(float(d.factor))] for d in self.derived]}
        blob = json.dumps(key, sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def sample_id(values: dict, names) -> str:
    """Hash (16 hex) of one design: its parameter names and exact float values."""
    blob = ";".join(f"{n}={float(values[n])!r}" for n in names).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


# --- parsing helpers ---------------------------------------------------------------
def _number(entry: dict, key: str, tag: str) -> float:
    v = entry.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{tag}: {key} = {v!r} must be a finite number")
    return float(v)


def _text(entry: dict, key: str, tag: str) -> str:
    v = entry.get(key)
    if not isinstance(v, str) or not v.strip():
        raise ValueError(f"{tag}: {key} = {v!r} must be a non-empty string")
    return v.strip()


def _known_field(entry: dict, tag: str) -> "hp.ParamSpec":
    name = entry.get("name")
    if not isinstance(name, str):
        raise ValueError(f"{tag}: name = {name!r} must be a Params field name")
    try:
        return hp.spec(name)
    except ValueError as exc:
        raise ValueError(f"{tag}: {exc}") from None


def _entry(e, kind: str, i: int, where: str, allowed: set[str]) -> str:
    """Check the shape of entry ``i`` of ``kind``; return its tag for messages."""
    tag = f"{where}: {kind}[{i}]"
    if not isinstance(e, dict):
        raise ValueError(f"{tag}: expected a table, got {e!r}")
    tag = f"{tag} {e.get('name')!r}"
    unknown = set(e) - allowed
    if unknown:
        raise ValueError(f"{tag}: unknown key(s) {sorted(unknown)} "
                         f"(allowed: {', '.join(sorted(allowed))})")
    return tag


def _pinned_base(manifest: dict) -> BaseDesign | None:
    """The base design a manifest pinned (None for a space around the nominal)."""
    rec = manifest.get("base_design")
    if not rec:
        return None
    values = manifest["base_params"]
    return BaseDesign(rec["source"], rec.get("name", ""),
                      tuple((n, float(values[n])) for n in hp.NAMES))


def _parse_parameter(e, i: int, where: str, base: dict | None = None) -> Parameter:
    tag = _entry(e, "parameter", i, where, _PARAM_KEYS)
    s = _known_field(e, tag)
    unit = _text(e, "unit", tag)
    if unit != s.unit:
        raise ValueError(f"{tag}: unit = {unit!r} differs from the model's unit {s.unit!r} "
                         "(values are in the unit of the Params field)")
    lo, hi = _number(e, "lo", tag), _number(e, "hi", tag)
    nominal = _number(e, "nominal", tag) if "nominal" in e else \
        float(base[s.name] if base is not None else s.nominal)
    scale = e.get("scale", "linear")
    if scale not in SCALES:
        raise ValueError(f"{tag}: scale = {scale!r} must be one of {', '.join(SCALES)}")
    if not lo < hi:
        raise ValueError(f"{tag}: lo = {lo:g} must be below hi = {hi:g} {unit}")
    for label, v in (("lo", lo), ("hi", hi)):
        if not s.lo <= v <= s.hi:
            raise ValueError(f"{tag}: {label} = {v:g} {unit} is outside the model's range "
                             f"[{s.lo:g}, {s.hi:g}] {unit}")
    if scale == "log" and lo <= 0.0:
        raise ValueError(f"{tag}: scale = 'log' needs lo > 0, got lo = {lo:g} {unit}")
    if not lo <= nominal <= hi:
        raise ValueError(f"{tag}: nominal = {nominal:g} {unit} is outside its bounds "
                         f"[{lo:g}, {hi:g}] {unit}")
    kind = e.get("kind", default_kind(s.name))
    if kind not in KINDS:
        raise ValueError(f"{tag}: kind = {kind!r} must be one of {', '.join(KINDS)}")
    return Parameter(s.name, unit, nominal, lo, hi, scale, _text(e, "description", tag),
                     kind)


def _parse_derived(e, i: int, where: str, base: dict | None = None) -> Derived:
    tag = _entry(e, "derived", i, where, _DERIVED_KEYS)
    s = _known_field(e, tag)
    source = _text(e, "source", tag)
    if e.get("factor") == "nominal":
        # keep the ratio of the base design's values (default Params.nominal())
        nominal = hp.Params(base) if base is not None else hp.Params.nominal()
        src = _known_field({"name": source}, f"{tag}: source")
        if getattr(nominal, src.name) <= 0.0:
            raise ValueError(f"{tag}: factor = 'nominal' needs a positive nominal "
                             f"{source}, got {getattr(nominal, src.name):g}")
        e = dict(e, factor=getattr(nominal, s.name) / getattr(nominal, src.name))
    factor = _number(e, "factor", tag)
    if factor <= 0.0:
        raise ValueError(f"{tag}: factor = {factor:g} must be > 0")
    return Derived(s.name, source, factor, _text(e, "description", tag))
