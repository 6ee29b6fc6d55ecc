"""``load_anatomy(source, resolution)``: the one entry point the scene builder uses."""
from __future__ import annotations

from pathlib import Path

from .builtin import RESOLUTIONS, builtin_tongue
from .icp import load_icp
from .io import read_anatomy
from .model import Anatomy, AnatomyError

DATA_DIR = Path(__file__).resolve().parents[2] / "data"


def builtin_file(resolution: str) -> Path:
    """Path of the generated built-in tongue file in the repository's ``data/`` folder."""
    return DATA_DIR / f"builtin_tongue_{resolution}.npz"


def load_anatomy(source: str, resolution: str = "medium") -> Anatomy:
    """Load an anatomy.

    source : ``"builtin:tongue"`` (the file ``data/builtin_tongue_<resolution>.npz`` when present,
        otherwise the same model generated in memory) or ``"icp:<directory>"`` (the ICP ANSYS files).
    resolution : ``coarse`` | ``medium`` | ``fine`` (built-in only).
    """
    if source == "builtin:tongue":
        if resolution not in RESOLUTIONS:
            raise AnatomyError(f"unknown builtin tongue resolution {resolution!r}; expected one of {sorted(RESOLUTIONS)}")
        f = builtin_file(resolution)
        if f.is_file():
            return read_anatomy(f)
        return builtin_tongue(resolution)
    if source.startswith("icp:"):
        d = source[4:]
        if not d:
            raise AnatomyError("icp: source needs a directory, e.g. 'icp:/path/to/artisynth_tongue'")
        return load_icp(d)
    raise AnatomyError(f"unknown anatomy source {source!r}; expected 'builtin:tongue' or 'icp:<directory>'")
