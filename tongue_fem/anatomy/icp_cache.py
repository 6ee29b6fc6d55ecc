"""On-disk cache of the assembled ICP model, content-addressed (private to :func:`~.icp.load_icp`).

Reading and assembling the ICP ANSYS files takes ~0.3 s (most of a short run's set-up); the
result depends only on the bytes of those files, the resolved folder (it is named in the
anatomy's ``source`` and ``info``), the loader's parameters (tissue density [kg/m^3], spring
stiffness [N/m]) and the code that assembles them. The cache key is the SHA-256 of all of them:
the files' bytes, the folder, the parameters, the source bytes of the modules the assembly runs
through (:data:`CODE_MODULES`, so any edit of the loader makes a new key without a version to bump
by hand), :data:`CACHE_VERSION` and the NumPy and Python versions. A hit returns the
:class:`~.model.Anatomy` that assembling the files would give, array for array (the entry is the
exact ``anatomy_to_arrays`` form of :mod:`.io`, uncompressed, ``info`` in its own key order).

Location: the folder named by the environment variable ``TONGUE_FEM_CACHE_DIR`` (``""``, ``0``,
``off``, ``no`` or ``none`` turn the cache off), else ``$XDG_CACHE_HOME/tongue_fem`` (default
``~/.cache/tongue_fem``; ``%LOCALAPPDATA%\\tongue_fem\\cache`` on Windows). Never inside the
repository.

Safety: an entry is ``MAGIC``, the key, the SHA-256 of the payload, then the payload (an ``.npz``
read with ``allow_pickle=False``); it is written to a temporary file in the cache folder and
renamed over the entry (atomic: a reader sees the old entry, the new one or none). An entry that
cannot be read, is truncated, fails its checksum or names another key is ignored and rebuilt;
a cache folder that cannot be written to is ignored (the model is then assembled every time).
The library never prints: failures are silent by design, the result being the same either way.
After a new entry is written the folder keeps only the ``KEEP_ENTRIES`` most recently used ones
(a hit refreshes an entry's time).
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .io import anatomy_from_arrays, anatomy_to_arrays
from .model import Anatomy

CACHE_VERSION = 1
KEEP_ENTRIES = 8  # entries kept per cache folder, the most recently used (:func:`prune`)
MAGIC = f"tongue_fem icp cache {CACHE_VERSION}\n".encode()
ENV = "TONGUE_FEM_CACHE_DIR"
_OFF = {"", "0", "off", "no", "none", "false"}
_PACKAGE = Path(__file__).resolve().parents[1]
#: the package modules (relative to ``tongue_fem/``) the assembly's result depends on
CODE_MODULES = ("anatomy/icp.py", "anatomy/icp_cache.py", "anatomy/ansys.py", "anatomy/ansys_macros.py",
                "anatomy/geometry.py", "anatomy/icp_checks.py", "anatomy/model.py", "anatomy/io.py",
                "anatomy/muscle_names.py", "mesh/mesh.py", "mesh/surface.py", "mesh/_surface_kernels.py",
                "errors.py")


def cache_dir() -> Path | None:
    """The cache folder (see the module docstring), or None when the cache is turned off."""
    env = os.environ.get(ENV)
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env).expanduser()
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "tongue_fem" / "cache"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "tongue_fem"


def cache_key(d: Path, names, params) -> str:
    """SHA-256 hex digest of everything the assembled model depends on (module docstring).

    d : the resolved ICP folder; names : the file names read from it (in order); params : the
    loader's numeric parameters (tissue density [kg/m^3], spring stiffness [N/m]).
    Raises OSError when a file cannot be read (the caller then assembles without the cache).
    """
    h = hashlib.sha256()

    def put(tag: str, data: bytes) -> None:
        h.update(f"{tag}:{len(data)}:".encode())
        h.update(data)

    put("version", f"{CACHE_VERSION} numpy {np.__version__} python {sys.version_info[:3]}".encode())
    put("dir", str(d).encode("utf-8", "surrogateescape"))
    put("params", repr(tuple(float(p) for p in params)).encode())
    for m in CODE_MODULES:
        put(f"code {m}", (_PACKAGE / m).read_bytes())
    for n in names:
        put(f"file {n}", (Path(d) / n).read_bytes())
    return h.hexdigest()


def entry_path(folder: Path, key: str) -> Path:
    return Path(folder) / f"icp-{key[:40]}.npz"


def read_entry(path: Path, key: str) -> Anatomy | None:
    """The Anatomy stored under ``key`` at ``path``; None when absent, damaged or another key's."""
    try:
        raw = Path(path).read_bytes()
    except OSError:
        return None
    head = len(MAGIC) + 2 * 65
    if len(raw) < head or not raw.startswith(MAGIC):
        return None
    k, digest = raw[len(MAGIC):len(MAGIC) + 64], raw[len(MAGIC) + 65:len(MAGIC) + 129]
    payload = raw[head:]
    if k.decode("ascii", "replace") != key or hashlib.sha256(payload).hexdigest().encode() != digest:
        return None
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as z:
            return anatomy_from_arrays({n: z[n] for n in z.files})
    except Exception:  # noqa: BLE001 - a damaged entry of any kind is rebuilt, never fatal
        return None


def write_entry(path: Path, key: str, anatomy: Anatomy) -> bool:
    """Store ``anatomy`` under ``key`` at ``path`` atomically; False (nothing written) on failure."""
    arrays = anatomy_to_arrays(anatomy)
    arrays["info"] = np.array(json.dumps(anatomy.info))  # its own key order, not sorted as in .io
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    payload = buf.getvalue()
    data = MAGIC + key.encode() + b"\n" + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        return True
    except OSError:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        return False


def prune(folder: Path, keep: int | None = None) -> int:
    """Remove all but the ``keep`` most recently used entries of the folder (by modification time,
    which a hit refreshes); returns how many were removed. Entries of older keys (an edited loader,
    another version) would otherwise stay forever (~0.4 MB each). A file that cannot be removed
    (in use, or gone already) is left. keep: default ``KEEP_ENTRIES``."""
    keep = KEEP_ENTRIES if keep is None else int(keep)
    try:
        entries = [(p.stat().st_mtime, p.name, p) for p in Path(folder).glob("icp-*.npz")]
    except OSError:
        return 0
    removed = 0
    for _, _, p in sorted(entries, reverse=True)[keep:]:
        try:
            p.unlink()
            removed += 1
        except OSError:
            pass
    return removed


def cached(d: Path, names, params, build) -> Anatomy:
    """``build()``'s Anatomy, from the cache when it holds the entry of this key, else built and
    stored (see the module docstring); ``build`` runs whenever the cache is off or unusable."""
    folder = cache_dir()
    if folder is None:
        return build()
    try:
        key = cache_key(d, names, params)
    except OSError:
        return build()  # an unreadable file: the loader names it
    path = entry_path(folder, key)
    hit = read_entry(path, key)
    if hit is not None:
        try:
            os.utime(path)  # most recently used (prune keeps the newest)
        except OSError:
            pass
        return hit
    anatomy = build()
    if write_entry(path, key, anatomy):
        prune(folder)
    return anatomy
