"""Parsers for the ANSYS text files of the ICP tongue model (nodes, elements, macros).

Every parser raises :class:`AnatomyError` naming the file and the 1-based line number of a
malformed line. ANSYS ids are 1-based and sparse: the parsers return the ids as read.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .model import AnatomyError

_NUM = re.compile(r"[+-]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?")


def _lines(path: Path):
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise AnatomyError(f"cannot read {path}: {exc}") from exc
    text = raw.decode("latin-1").replace("\r\n", "\n").replace("\r", "\n")
    return text.split("\n")


def read_nodes(path) -> tuple[np.ndarray, np.ndarray]:
    """ANSYS node file ``id x y z`` (free or fixed width, numbers may touch) -> (ids (n,), xyz (n, 3) [m])."""
    ids, xyz = [], []
    for ln, line in enumerate(_lines(path), 1):
        s = line.strip()
        if not s or s.startswith("!"):
            continue
        nums = _NUM.findall(s)
        if len(nums) < 4:
            raise AnatomyError(f"{path}:{ln}: expected 'id x y z', got {s[:60]!r}")
        try:
            ids.append(int(nums[0]))
            xyz.append([float(v) for v in nums[1:4]])
        except ValueError as exc:
            raise AnatomyError(f"{path}:{ln}: bad number in {s[:60]!r}") from exc
    if not ids:
        raise AnatomyError(f"{path}: no nodes")
    ids = np.array(ids, np.int64)
    if len(np.unique(ids)) != len(ids):
        raise AnatomyError(f"{path}: duplicate node ids")
    return ids, np.array(xyz, np.float64)


def read_xyz(path) -> np.ndarray:
    """Plain ``x y z`` rows -> (n, 3)."""
    rows = []
    for ln, line in enumerate(_lines(path), 1):
        s = line.strip()
        if not s:
            continue
        nums = _NUM.findall(s)
        if len(nums) != 3:
            raise AnatomyError(f"{path}:{ln}: expected 'x y z', got {s[:60]!r}")
        rows.append([float(v) for v in nums])
    return np.array(rows, np.float64).reshape(-1, 3)


def read_elems(path) -> dict:
    """ANSYS element file ``I J K L M N O P MAT TYPE REAL SECNUM ESYS ELEMID``.

    Returns dict of arrays: ``nodes`` (ne, 8) int64 (0 = unused), ``mat``, ``type``, ``real``, ``id`` (ne,).
    """
    rows = []
    for ln, line in enumerate(_lines(path), 1):
        s = line.strip()
        if not s or s.startswith("!"):
            continue
        parts = s.split()
        if len(parts) != 14:
            raise AnatomyError(f"{path}:{ln}: expected 14 integers (8 nodes, MAT TYPE REAL SECNUM ESYS ELEMID), "
                               f"got {len(parts)}: {s[:60]!r}")
        try:
            rows.append([int(p) for p in parts])
        except ValueError as exc:
            raise AnatomyError(f"{path}:{ln}: non-integer field in {s[:60]!r}") from exc
    if not rows:
        raise AnatomyError(f"{path}: no elements")
    a = np.array(rows, np.int64)
    return {"nodes": a[:, :8], "mat": a[:, 8], "type": a[:, 9], "real": a[:, 10], "id": a[:, 13], "path": str(path)}


def read_index_list(path) -> np.ndarray:
    """Whitespace-separated integers (ArtiSynth 0-based node lists) -> (k,) int64."""
    out = []
    for ln, line in enumerate(_lines(path), 1):
        for tok in line.split():
            try:
                out.append(int(tok))
            except ValueError as exc:
                raise AnatomyError(f"{path}:{ln}: not an integer: {tok!r}") from exc
    return np.array(out, np.int64)


# ------------------------------------------------------------------ macros
def _strip(line: str) -> str:
    return line.split("!", 1)[0].strip()


def _value(tok: str, variables: dict, path, ln) -> float:
    tok = tok.strip()
    if tok == "":
        raise AnatomyError(f"{path}:{ln}: empty value")
    try:
        return float(tok)
    except ValueError:
        pass
    key = tok.upper()
    if key in variables:
        return variables[key]
    raise AnatomyError(f"{path}:{ln}: unknown symbol {tok!r}")


def parse_components(path, all_elems=None, all_nodes=None) -> tuple[dict, dict]:
    """Interpret the ESEL/NSEL/CM/CMSEL/CMGRP commands of an ANSYS macro.

    Supports ``ESEL|NSEL, S|A|U|R, ELEM|NODE, , VMIN [, VMAX [, VINC]]``, ``ESEL,NONE``, ``ESEL,ALL``,
    ``CM, name, ELEM|NODE``, ``CMSEL, S|A|U, name``, ``CMGRP, name, c1, c2, ...`` and scalar
    assignments ``name = number`` (used as VMIN/VMAX). Other commands are ignored.
    Ids outside ``all_elems`` / ``all_nodes`` (when given) are dropped, as ANSYS only selects existing ids.

    Returns (element components {name: sorted id array}, node components {name: sorted id array}).
    """
    variables: dict = {}
    sel = {"ELEM": set(), "NODE": set()}
    comps = {"ELEM": {}, "NODE": {}}
    universe = {"ELEM": None if all_elems is None else set(int(i) for i in all_elems),
                "NODE": None if all_nodes is None else set(int(i) for i in all_nodes)}
    for ln, line in enumerate(_lines(path), 1):
        s = _strip(line)
        if not s:
            continue
        m = re.match(r"^([A-Za-z_]\w*)\s*=\s*([^,]+)$", s)
        if m and not s.upper().startswith(("ESEL", "NSEL", "CM", "*")):
            try:
                variables[m.group(1).upper()] = float(_NUM.findall(m.group(2))[0])
            except (IndexError, ValueError):
                pass  # a string assignment (muscle names): not needed
            continue
        f = [t.strip() for t in s.split(",")]
        cmd = f[0].upper()
        if cmd in ("ESEL", "NSEL"):
            kind = "ELEM" if cmd == "ESEL" else "NODE"
            typ = f[1].upper() if len(f) > 1 else ""
            if typ == "NONE":
                sel[kind] = set()
                continue
            if typ == "ALL":
                sel[kind] = set(universe[kind] or ())
                continue
            if typ not in ("S", "A", "U", "R") or len(f) < 5:
                raise AnatomyError(f"{path}:{ln}: cannot parse selection {s!r}")
            item = f[2].upper()
            if item != kind:
                raise AnatomyError(f"{path}:{ln}: {cmd} on item {item!r} not supported")
            vmin = int(round(_value(f[4], variables, path, ln)))
            vmax = int(round(_value(f[5], variables, path, ln))) if len(f) > 5 and f[5] else vmin
            vinc = int(round(_value(f[6], variables, path, ln))) if len(f) > 6 and f[6] else 1
            if vmax < vmin or vinc <= 0:
                raise AnatomyError(f"{path}:{ln}: bad range in {s!r}")
            ids = set(range(vmin, vmax + 1, vinc))
            if universe[kind] is not None:
                ids &= universe[kind]
            if typ == "S":
                sel[kind] = ids
            elif typ == "A":
                sel[kind] |= ids
            elif typ == "U":
                sel[kind] -= ids
            else:
                sel[kind] &= ids
        elif cmd == "CM":
            if len(f) < 3:
                raise AnatomyError(f"{path}:{ln}: cannot parse {s!r}")
            kind = f[2].upper()
            if kind not in ("ELEM", "NODE"):
                raise AnatomyError(f"{path}:{ln}: CM entity {kind!r} not supported")
            comps[kind][f[1].upper()] = set(sel[kind])
        elif cmd == "CMSEL":
            if len(f) < 3:
                raise AnatomyError(f"{path}:{ln}: cannot parse {s!r}")
            typ, name = f[1].upper(), f[2].upper()
            kind = "ELEM" if name in comps["ELEM"] else ("NODE" if name in comps["NODE"] else None)
            if kind is None:
                continue  # a component made by another macro (contact elements): not needed here
            c = comps[kind][name]
            if typ == "S":
                sel[kind] = set(c)
            elif typ == "A":
                sel[kind] |= c
            elif typ == "U":
                sel[kind] -= c
            elif typ == "R":
                sel[kind] &= c
        elif cmd == "CMGRP":
            members = [t.upper() for t in f[2:] if t]
            for kind in ("ELEM", "NODE"):
                if members and all(mm in comps[kind] for mm in members):
                    comps[kind][f[1].upper()] = set().union(*(comps[kind][mm] for mm in members))
    out = tuple({k: np.array(sorted(v), np.int64) for k, v in comps[kind].items()} for kind in ("ELEM", "NODE"))
    return out


def parse_fibers(path) -> tuple[list, list]:
    """Fibers.mac -> (bundle order [muscle index 1..], {muscle index: [chains of ANSYS node ids]}).

    Reads ``FIBER(node, fiber, muscle) = id``, ``NB_NODES_FIBER(fiber, muscle) = n`` and
    ``NB_FIBERS(muscle) = n``; each chain keeps its first n nodes.
    Returns (n_fibers per muscle (list), chains per muscle (list of lists of (k,) int64)).
    """
    fib: dict = {}
    nbn: dict = {}
    nbf: dict = {}
    pat = re.compile(r"^(FIBER|NB_NODES_FIBER|NB_FIBERS)\s*\(([^)]*)\)\s*=\s*(.+)$", re.I)
    for ln, line in enumerate(_lines(path), 1):
        s = _strip(line)
        if not s:
            continue
        m = pat.match(s)
        if not m:
            continue
        name = m.group(1).upper()
        try:
            idx = tuple(int(v) for v in m.group(2).split(","))
            val = int(float(m.group(3).strip()))
        except ValueError as exc:
            raise AnatomyError(f"{path}:{ln}: cannot parse {s!r}") from exc
        want = {"FIBER": 3, "NB_NODES_FIBER": 2, "NB_FIBERS": 1}[name]
        if len(idx) != want:
            raise AnatomyError(f"{path}:{ln}: {name} needs {want} indices, got {s!r}")
        {"FIBER": fib, "NB_NODES_FIBER": nbn, "NB_FIBERS": nbf}[name][idx] = val
    if not nbf:
        raise AnatomyError(f"{path}: no NB_FIBERS entries")
    n_muscles = max(k[0] for k in nbf)
    counts, chains = [], []
    for mu in range(1, n_muscles + 1):
        nf = nbf.get((mu,), 0)
        counts.append(nf)
        lst = []
        for fi in range(1, nf + 1):
            nn = nbn.get((fi, mu))
            if nn is None:
                raise AnatomyError(f"{path}: NB_NODES_FIBER({fi},{mu}) missing")
            try:
                ch = [fib[(k, fi, mu)] for k in range(1, nn + 1)]
            except KeyError as exc:
                raise AnatomyError(f"{path}: FIBER{exc.args[0]} missing (fiber {fi} of muscle {mu} has {nn} nodes)")
            lst.append(np.array(ch, np.int64))
        chains.append(lst)
    return counts, chains


def parse_muscle_names(path) -> list:
    """``muscleName(i) = 'GGP_L'`` assignments of CreateMuscles.mac, in index order."""
    names = {}
    pat = re.compile(r"^muscleName\s*\(\s*(\d+)\s*\)\s*=\s*'([^']+)'", re.I)
    for line in _lines(path):
        m = pat.match(_strip(line))
        if m:
            names[int(m.group(1))] = m.group(2).strip()
    return [names[k] for k in sorted(names)]
