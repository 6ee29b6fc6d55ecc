"""Scene files: TOML -> validated, frozen config -> Model, integrator and run settings.

Only what a scene names is built: no contact, hyoid or muscle object exists (and so no such code
runs) in a scene without the ``[contact]``, ``[hyoid]`` or ``[muscles]`` section.

Every key is checked against :mod:`tongue_fem.scene_schema`; any problem raises
:class:`SceneError` naming the file and the key.
"""
from __future__ import annotations

import copy
import json
import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ._sets import unique
from .errors import SceneError
from .datasets import DatasetError, resolve_icp_source
from . import overrides as _overrides
from .overrides import parse_value  # noqa: F401  (re-exported: the --set value syntax)
from .scene_schema import LIST_SECTIONS, SECTIONS, SURFACE_KEYS, Key


# Quality presets (issue 9): what each sets unless the scene sets it itself. The numbers behind
# them are measured by scripts/bench_tradeoffs.py and stated in the README.
QUALITY_PRESETS = {
    # measured by scripts/bench_tradeoffs.py (docs/TRADEOFFS.md), Figure 5 scene, 0.1 s window:
    # preview 0.042 mm landmark error at 3.3 CPU s per simulated s (13x cheaper than paper)
    "preview": {"time.integrator": "backward_euler", "mesh.formulation": "fbar", "mesh.resolution": "medium"},
    # paper: 1e-4 mm from the dt-converged reference at 44 CPU s per simulated s
    "paper": {"time.integrator": "central_difference", "mesh.formulation": "fbar", "mesh.resolution": "medium",
              "time.safety": 0.9},
    # converged: finer mesh (the resolution, not the step, dominates the error) and half the step
    "converged": {"time.integrator": "central_difference", "mesh.formulation": "fbar", "mesh.resolution": "fine",
                  "time.safety": 0.5},
}


def _freeze(obj):
    if isinstance(obj, dict):
        return MappingProxyType({k: _freeze(v) for k, v in obj.items()})
    if isinstance(obj, list):
        return tuple(_freeze(v) for v in obj)
    return obj


def _thaw(obj):
    if isinstance(obj, (dict, MappingProxyType)):
        return {k: _thaw(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return [_thaw(v) for v in obj]
    return obj


@dataclass(frozen=True)
class SceneConfig:
    """A validated scene: ``data`` holds every section with defaults filled in (read-only).

    ``source`` is the file it came from (or "<dict>"), ``base_dir`` the folder relative paths
    resolve against, ``given`` the set of "section.key" names the scene itself set.
    """

    data: MappingProxyType
    source: str
    base_dir: str
    given: frozenset

    def __getitem__(self, section):
        return self.data[section]

    def get(self, section, default=None):
        return self.data.get(section, default)

    def has(self, section: str) -> bool:
        """Did the scene name this section (e.g. contact, hyoid, muscles)?"""
        return section in self.given_sections

    @property
    def given_sections(self) -> set:
        return {g.split(".")[0] for g in self.given}

    def to_dict(self) -> dict:
        return _thaw(self.data)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, default=str)


# ---------------------------------------------------------------- validation
def _err(src, where, msg):
    return SceneError(f"{src}: [{where}] {msg}")


def _check_number(src, where, key: Key, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(src, where, f"{key.name} must be a number{' in ' + key.unit if key.unit else ''}, got {v!r}")
    v = float(v)
    if not np.isfinite(v):
        raise _err(src, where, f"{key.name} must be finite, got {v}")
    if key.gt is not None and not v > key.gt:
        raise _err(src, where, f"{key.name} must be > {key.gt:g}{' ' + key.unit if key.unit else ''}, got {v:g}")
    if key.min is not None and v < key.min:
        raise _err(src, where, f"{key.name} must be >= {key.min:g}{' ' + key.unit if key.unit else ''}, got {v:g}")
    if key.max is not None and v > key.max:
        raise _err(src, where, f"{key.name} must be <= {key.max:g}, got {v:g}")
    return v


def _check_value(src, where, key: Key, v):
    k = key.kind
    if k == "float":
        return _check_number(src, where, key, v)
    if k == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise _err(src, where, f"{key.name} must be an integer, got {v!r}")
        return int(_check_number(src, where, key, v))
    if k == "bool":
        if not isinstance(v, bool):
            raise _err(src, where, f"{key.name} must be true or false, got {v!r}")
        return v
    if k == "str":
        if not isinstance(v, str):
            raise _err(src, where, f"{key.name} must be a string, got {v!r}")
        if key.choices and v not in key.choices:
            raise _err(src, where, f"{key.name} = {v!r} is not one of {list(key.choices)}")
        return v
    if k in ("vec3", "ints3"):
        if not isinstance(v, list) or len(v) != 3:
            raise _err(src, where, f"{key.name} must be a list of 3 numbers{' [' + key.unit + ']' if key.unit else ''}, got {v!r}")
        out = []
        for x in v:
            if k == "ints3" and (isinstance(x, bool) or not isinstance(x, int)):
                raise _err(src, where, f"{key.name} must hold 3 integers, got {v!r}")
            out.append(_check_number(src, where, key, x))
        return [int(x) for x in out] if k == "ints3" else out
    if k == "strs":
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise _err(src, where, f"{key.name} must be a list of strings, got {v!r}")
        return list(v)
    if k == "number_or_list":
        if isinstance(v, list):
            return [_check_number(src, where, key, x) for x in v]
        return _check_number(src, where, key, v)
    if k == "table":
        if not isinstance(v, dict):
            raise _err(src, where, f"{key.name} must be a table, got {v!r}")
        return v
    if k == "dt":
        if v == "auto":
            return v
        return _check_number(src, where, Key(key.name, "float", unit="s", gt=0.0), v)
    if k == "head":
        if isinstance(v, str):
            if v not in ("upright", "supine", "prone", "head_down"):
                raise _err(src, where, f"head = {v!r} is not one of upright, supine, prone, head_down or an angle in degrees")
            return v
        return _check_number(src, where, Key(key.name, "float", min=-360.0, max=360.0), v)
    if k == "selector":
        if isinstance(v, str):
            return v
        if isinstance(v, list) and v and all(isinstance(x, str) for x in v):
            return v
        raise _err(src, where, f"{key.name} must be a node-set name, a selector string or a list of them, got {v!r}")
    raise AssertionError(k)


def _validate_table(src, where, spec: list, table: dict, given: set, prefix: str, origins=None) -> dict:
    origins = origins or {}
    if not isinstance(table, dict):
        raise _err(src, where, f"must be a table, got {table!r}")
    names = {k.name: k for k in spec}
    for k in table:
        if k not in names:
            raise _err(origins.get(f"{prefix}.{k}", src), where, f"unknown key {k!r}; known keys: {sorted(names)}")
    out = {}
    for key in spec:
        # None (no TOML spelling; it comes from a SceneConfig's to_dict()) means "the default"
        if key.name in table and table[key.name] is not None:
            out[key.name] = _check_value(origins.get(f"{prefix}.{key.name}", src), where, key, table[key.name])
            given.add(f"{prefix}.{key.name}")
        elif key.required:
            raise _err(src, where, f"missing required key {key.name!r}")
        else:
            out[key.name] = copy.deepcopy(key.default)
    return out


def validate(raw: dict, source: str = "<dict>", base_dir: str | Path = ".", origins: dict | None = None) -> SceneConfig:
    """Check a scene dict key by key; fill defaults; return a frozen SceneConfig.

    origins : {"section.key": label} of the keys set by overrides; their errors name the label
    (``--set KEY``, ``--duration``) instead of ``source``.
    """
    src = source
    origins = origins or {}
    if not isinstance(raw, dict):
        raise SceneError(f"{src}: a scene must be a TOML table")
    for sec in raw:
        if sec not in SECTIONS:
            by = next((v for k, v in origins.items() if k.split(".")[0] == sec), src)
            raise SceneError(f"{by}: unknown section [{sec}]; known sections: {sorted(SECTIONS)}")
    given: set = set()
    data: dict = {}
    for sec, spec in SECTIONS.items():
        if spec == "list":
            items = raw.get(sec, [])
            if isinstance(items, dict):
                items = [items]
            if not isinstance(items, list):
                raise _err(src, sec, "must be an array of tables ([[%s]])" % sec)
            data[sec] = [_validate_table(src, f"[{sec}] #{i + 1}", LIST_SECTIONS[sec], it, given, sec, origins)
                         for i, it in enumerate(items)]
            if items:
                given.add(f"{sec}.nodes")
            continue
        tab = raw.get(sec, {})
        if sec in raw:
            given.add(f"{sec}.")
        data[sec] = _validate_table(src, sec, spec, tab, given, sec, origins)

    # presets fill what the scene did not set itself
    q = data["time"]["quality"]
    if q is not None:
        for dotted, val in QUALITY_PRESETS[q].items():
            s, k = dotted.split(".")
            if dotted not in given:
                data[s][k] = val

    # cross-key checks
    m = data["material"]
    if m["bulk_modulus"] is None:
        m["bulk_modulus"] = 10.0 * m["c10"]
    if data["output"]["directory"] is None:
        data["output"]["directory"] = str(Path("results") / data["scene"]["name"])
    c = data["contact"]
    if "contact." in given and not c["pairs"]:
        raise _err(src, "contact", "pairs must name at least one contact pair")
    npairs = len(c["pairs"])
    for k in ("fkn", "ftoln"):
        if isinstance(c[k], list) and len(c[k]) != npairs:
            raise _err(src, "contact", f"{k} has {len(c[k])} values for {npairs} pairs")
    for name, surf in c["surfaces"].items():
        where = f"contact.surfaces.{name}"
        if not isinstance(surf, dict) or surf.get("type") not in SURFACE_KEYS:
            raise _err(src, where, f"type must be one of {sorted(SURFACE_KEYS)}")
        extra = set(surf) - SURFACE_KEYS[surf["type"]]
        if extra:
            raise _err(src, where, f"unknown key(s) {sorted(extra)} for a {surf['type']}")
        for need in SURFACE_KEYS[surf["type"]] - {"scale", "flip"}:
            if need not in surf:
                raise _err(src, where, f"missing key {need!r}")
        for vk in ("point", "normal", "center"):
            if vk in surf:
                _check_value(src, where, Key(vk, "vec3", unit="m"), surf[vk])
        if "normal" in surf and np.linalg.norm(surf["normal"]) == 0:
            raise _err(src, where, "normal must not be zero")
        if "radius" in surf:
            _check_number(src, where, Key("radius", "float", unit="m", gt=0.0), surf["radius"])
        if "file" in surf:
            p = Path(base_dir) / surf["file"]
            if not p.exists():
                raise _err(src, where, f"file {str(p)!r} does not exist")
    mu = data["muscles"]
    for tab in ("lambda", "rho", "excitation", "max_force"):
        for name, v in mu[tab].items():
            key = {"lambda": Key(name, "float", gt=0.0, max=2.0), "rho": Key(name, "float", unit="N", gt=0.0),
                   "excitation": Key(name, "float", min=0.0, max=1.0),
                   "max_force": Key(name, "float", unit="N", min=0.0)}[tab]
            _check_value(src, f"muscles.{tab}", key, v)
    for name, sched in mu["schedule"].items():
        if (not isinstance(sched, list) or not sched
                or not all(isinstance(p, list) and len(p) == 2 for p in sched)):
            raise _err(src, "muscles.schedule", f"{name} must be a list of [time_s, fraction] pairs")
        ts = [_check_number(src, "muscles.schedule", Key(f"{name} time", "float", unit="s", min=0.0), p[0]) for p in sched]
        for p in sched:
            _check_number(src, "muscles.schedule", Key(f"{name} fraction", "float", gt=0.0, max=2.0), p[1])
        if any(b < a for a, b in zip(ts, ts[1:])):
            raise _err(src, "muscles.schedule", f"{name} times must not decrease")
    msrc = data["mesh"]["source"]
    try:
        icp_dir = resolve_icp_source(msrc, base_dir)
    except DatasetError as exc:
        raise _err(src, "mesh", f"source {msrc!r}: {exc}") from None
    if "acoustics." in given:
        ac = data["acoustics"]
        if not (msrc == "builtin:tongue" or icp_dir is not None):
            raise _err(src, "acoustics", f"needs a tongue with a palate and a pharynx (mesh.source builtin:tongue, "
                                         f"icp or icp:<dir>), got {msrc!r}")
        if not ac["frequency_max"] > ac["frequency_min"] + 2 * ac["frequency_step"]:
            raise _err(src, "acoustics", f"frequency_max ({ac['frequency_max']:g} Hz) must exceed frequency_min "
                                         f"({ac['frequency_min']:g} Hz) by more than two frequency_step")
    if not (msrc in ("builtin:box", "builtin:tongue") or icp_dir is not None):
        p = Path(base_dir) / msrc
        if not p.exists():
            raise _err(src, "mesh", f"source file {str(p)!r} does not exist")
    ref = data["mesh"]["reference"]
    if ref is not None and not (Path(base_dir) / ref).is_file():
        raise _err(src, "mesh", f"reference file {str(Path(base_dir) / ref)!r} does not exist (write it with "
                                f"`tongue-sim unload`)")
    if icp_dir is not None and not icp_dir.is_dir():
        raise _err(src, "mesh", f"source {msrc!r}: ICP folder {str(icp_dir)!r} does not exist")
    if data["mesh"]["element"] == "tet4" and msrc not in ("builtin:box", "builtin:tongue") and "mesh.element" in given:
        raise _err(src, "mesh", "element applies to builtin:box and builtin:tongue; other sources give their own cells")
    return SceneConfig(_freeze(data), src, str(base_dir), frozenset(given))


def apply_overrides(raw: dict, overrides: list[str] | dict | None, source: str = "--set") -> dict:
    """Apply ``section.key=value`` overrides (CLI ``--set``), a dict of values or
    :class:`~tongue_fem.overrides.Override` objects to a raw scene dict (a copy)."""
    return _overrides.apply(raw, overrides)[0]


def _given_raw(cfg: SceneConfig) -> dict:
    """The raw dict of what a scene set itself (re-validating the filled-in config instead would
    read its None defaults as values and mark every section as given)."""
    d = cfg.to_dict()
    raw: dict = {}
    for g in cfg.given:
        sec, _, key = g.partition(".")
        if SECTIONS.get(sec) == "list":
            raw[sec] = d[sec]
            continue
        tab = raw.setdefault(sec, {})
        if key:
            tab[key] = d[sec][key]
    return raw


def load_scene(path_or_dict, overrides=None) -> SceneConfig:
    """Read and validate a scene from a TOML file path, a TOML string-free dict, or a SceneConfig."""
    if isinstance(path_or_dict, SceneConfig):
        if overrides:
            raw, origins = _overrides.apply(_given_raw(path_or_dict), overrides)
            return validate(raw, path_or_dict.source, path_or_dict.base_dir, origins)
        return path_or_dict
    if isinstance(path_or_dict, dict):
        raw, origins = _overrides.apply(path_or_dict, overrides)
        return validate(raw, "<dict>", ".", origins)
    from .scene_file import read_scene_file, require_mesh

    raw, path = read_scene_file(path_or_dict)
    raw, origins = _overrides.apply(raw, overrides)
    require_mesh(raw, path)
    return validate(raw, str(path), str(path.parent), origins)


# ------------------------------------------------------------------ selectors
_CLAUSE = re.compile(r"^\s*([xyz])\s*(<=|>=|==|<|>)\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*$")


def select_nodes(selector, mesh, src: str = "<scene>", where: str = "fixed") -> np.ndarray:
    """Node indices for a selector: a node-set name, ``all``, ``boundary``, a comparison such as
    ``"x <= 0.0"``, clauses joined by ``and`` / ``or`` (not both), or a list of these (union).
    Parsed by a regular expression, never evaluated."""
    if isinstance(selector, (list, tuple)):
        parts = [select_nodes(s, mesh, src, where) for s in selector]
        return unique(np.concatenate(parts)) if parts else np.zeros(0, np.int64)
    s = selector.strip()
    if s in mesh.node_sets:
        return np.asarray(mesh.node_sets[s], np.int64)
    if s == "all":
        return np.arange(mesh.n_nodes)
    if s == "boundary":
        return mesh.boundary_nodes()
    if " and " in s and " or " in s:
        raise _err(src, where, f"selector {s!r} mixes 'and' and 'or'; use a list for unions")
    joiner = " or " if " or " in s else " and "
    X = mesh.nodes
    tol = 1e-9 * max(float(np.ptp(X, axis=0).max()), 1e-12)
    mask = None
    for clause in s.split(joiner):
        m = _CLAUSE.match(clause)
        if not m:
            raise _err(src, where, f"nodes = {selector!r}: not a node set ({sorted(mesh.node_sets)[:12]}...) "
                                   "nor a selector like \"x <= 0.0\"")
        ax, op, val = "xyz".index(m.group(1)), m.group(2), float(m.group(3))
        c = X[:, ax]
        cm = {"<=": c <= val + tol, ">=": c >= val - tol, "<": c < val - tol, ">": c > val + tol,
              "==": np.abs(c - val) <= tol}[op]
        mask = cm if mask is None else (mask | cm if joiner == " or " else mask & cm)
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        raise _err(src, where, f"nodes = {selector!r} selects no node")
    return idx
