"""tongue_fem: 3D finite-element biomechanics of the human tongue with lambda-model control.

After Buchaillard, Perrier & Payan (ICP/TIMC): a hexahedral total-Lagrangian tongue with Yeoh
tissue and activation stiffening, 11 muscles with macro-fibers driven by the lambda model
(equilibrium-point hypothesis) with delayed feedback, a rigid tetrahedral hyoid on springs,
augmented-Lagrangian contact with palate and teeth, and gravity for any head orientation.

Entry points: :func:`run_scene` (does what ``tongue-sim run`` does), :func:`load_scene`,
:func:`build_model`. The package never prints or configures logging on import.
"""
__version__ = "0.1.0"

__all__ = ["run_scene", "load_scene", "build_model", "info", "__version__"]


def __getattr__(name):  # lazy: importing tongue_fem stays cheap (no numba compilation)
    if name in ("run_scene", "info"):
        from . import run

        return getattr(run, name)
    if name == "load_scene":
        from .scene import load_scene

        return load_scene
    if name == "build_model":
        from .build import build_model

        return build_model
    raise AttributeError(f"module 'tongue_fem' has no attribute {name!r}")
