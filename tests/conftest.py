"""Shared fixtures.

``icp_dir``: the ICP model's geometry folder (reference data, never copied into the repository):
the environment variable ``TONGUE_FEM_ICP_DIR``, else ``../shared/reference/artisynth_tongue/
tongue3d/geometry`` relative to the repository root; a test that asks for it is skipped, with the
reason, when the folder is absent.
"""
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def icp_geometry_dir() -> Path:
    env = os.environ.get("TONGUE_FEM_ICP_DIR")
    return Path(env) if env else ROOT.parent / "shared" / "reference" / "artisynth_tongue" / "tongue3d" / "geometry"


@pytest.fixture(scope="session")
def icp_dir() -> Path:
    d = icp_geometry_dir()
    if not (d / "tongue.elem").is_file():
        pytest.skip(f"ICP model not found at {d} (set TONGUE_FEM_ICP_DIR; the model is not distributed with tongue_fem)")
    return d


@pytest.fixture(scope="session", autouse=True)
def _private_cache_dir(tmp_path_factory):
    """The suite's own cache folder (the ICP model cache, :mod:`tongue_fem.anatomy.icp_cache`), so
    the tests never write into the user's cache; child processes inherit it."""
    old = os.environ.get("TONGUE_FEM_CACHE_DIR")
    os.environ["TONGUE_FEM_CACHE_DIR"] = str(tmp_path_factory.mktemp("tongue_fem_cache"))
    yield
    if old is None:
        os.environ.pop("TONGUE_FEM_CACHE_DIR", None)
    else:
        os.environ["TONGUE_FEM_CACHE_DIR"] = old
