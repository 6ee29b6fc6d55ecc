"""Acoustics of a finished run, from its stored frames (``history.npz`` positions).

:func:`analyse` reads a result directory and returns the formants of every frame (or of one);
:func:`write_run_acoustics` is what ``run_scene`` calls after a scene with an ``[acoustics]``
section: it adds the per-frame series to ``history.npz`` (rewritten atomically)

    acoustics_formants (F, 4) [Hz], acoustics_bandwidths (F, 4) [Hz], acoustics_closure (F,) 0/1,
    acoustics_tract_length (F,) [m], acoustics_min_area (F,) [m^2]

(NaN for frames whose positions are not finite), writes the final formants and area function into
``summary.json`` under ``acoustics`` and draws ``acoustics.png``. The walls and the tongue boundary
come from the history (``surface_*``, ``contour_triangles``, ``reference_positions``), the anatomy
source and the ``[acoustics]`` parameters from the scene stored in the summary.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._sets import unique
from ..safe_files import atomic_write
from .tract import TractConfig, TractShape, VocalTract

__all__ = ["RunAcoustics", "vocal_tract_of_run", "analyse", "write_run_acoustics", "formants_report", "SERIES"]

SERIES = {"acoustics_formants": "Hz", "acoustics_bandwidths": "Hz", "acoustics_closure": "",
          "acoustics_tract_length": "m", "acoustics_min_area": "m^2"}


@dataclass
class RunAcoustics:
    """Per-frame acoustics of a run.

    frames (k,) int: the frames analysed (indices into history.npz); times (k,) [s];
    formants, bandwidths (k, n) [Hz]; closed (k,) bool; tract_length (k,) [m]; min_area (k,) [m^2];
    shapes {frame: TractShape} for the frames kept in full (frame 0 and ``frame``);
    frame : the selected frame; n_stored : the number of frames in history.npz;
    tract : the VocalTract; config : the TractConfig used; source : the anatomy source.
    """

    frames: np.ndarray
    times: np.ndarray
    formants: np.ndarray
    bandwidths: np.ndarray
    closed: np.ndarray
    tract_length: np.ndarray
    min_area: np.ndarray
    tract: VocalTract
    config: TractConfig
    shapes: dict = field(default_factory=dict)
    source: str = ""
    frame: int = -1
    n_stored: int = 0


def _read(result_dir):
    from ..output import read_history, read_summary

    d = Path(result_dir)
    if not (d / "history.npz").is_file():
        raise FileNotFoundError(f"{d}: no history.npz (not a tongue-sim result folder?)")
    h = read_history(d)
    try:
        s = read_summary(d)
    except (OSError, ValueError):
        s = {}
    return h, s


def _surfaces(h: dict) -> dict:
    out = {}
    for k in h:
        if k.startswith("surface_") and k.endswith("_vertices"):
            name = k[len("surface_"):-len("_vertices")]
            if f"surface_{name}_triangles" in h:
                out[name] = (h[k], h[f"surface_{name}_triangles"])
    return out


def vocal_tract_of_run(result_dir, config: TractConfig | None = None, history=None, summary=None):
    """(VocalTract, history dict, summary dict) of a result directory.

    config : TractConfig (default: the run's scene ``[acoustics]`` section, else the defaults).
    """
    if history is None or summary is None:
        history, summary = _read(result_dir)
    scene = summary.get("scene") or {}
    source = str((scene.get("mesh") or {}).get("source", ""))
    if config is None:
        config = TractConfig.from_mapping(scene.get("acoustics") or {})
    if "contour_triangles" not in history or not len(history["contour_triangles"]):
        raise ValueError(f"{result_dir}: history.npz has no contour_triangles (tongue boundary)")
    tract = VocalTract.from_surfaces(_surfaces(history), source, history["contour_triangles"],
                                     history["reference_positions"], config)
    return tract, history, summary


def analyse(result_dir, frame: int | None = None, config: TractConfig | None = None,
            all_frames: bool = True) -> RunAcoustics:
    """Formants of a result directory's frames.

    frame : index of the frame kept in full (negative counts from the end; default the last frame
        with finite positions); all_frames : also compute the formants of every frame (else only
        the initial frame and ``frame``).
    """
    tract, h, s = vocal_tract_of_run(result_dir, config)
    pos = np.asarray(h["positions"], float)
    times = np.asarray(h.get("time", np.arange(len(pos))), float)
    n_f = len(pos)
    if n_f == 0:
        raise ValueError(f"{result_dir}: history.npz holds no frame")
    finite = np.array([np.all(np.isfinite(p)) for p in pos])
    if frame is None:
        ok = np.flatnonzero(finite)
        if len(ok) == 0:
            raise ValueError(f"{result_dir}: no frame has finite positions")
        frame = int(ok[-1])
    elif not -n_f <= int(frame) < n_f:
        raise ValueError(f"{result_dir}: frame {frame} is outside 0..{n_f - 1}")
    frame = int(frame) % n_f
    if not finite[frame]:
        raise ValueError(f"{result_dir}: frame {frame} (t = {times[frame]:g} s) has non-finite positions")
    frames = np.arange(n_f) if all_frames else unique([0, frame])
    n = tract.config.n_formants
    F = np.full((len(frames), n), np.nan)
    B = np.full((len(frames), n), np.nan)
    closed = np.zeros(len(frames), bool)
    length = np.full(len(frames), np.nan)
    amin = np.full(len(frames), np.nan)
    shapes = {}
    for j, k in enumerate(frames):
        if not finite[k]:
            continue
        sh: TractShape = tract.shape(pos[k])
        F[j], B[j] = sh.formants.frequencies, sh.formants.bandwidths
        closed[j] = sh.area_function.closed
        length[j] = sh.area_function.tract_length
        amin[j] = sh.area_function.min_area
        if k in (0, frame):
            shapes[int(k)] = sh
    source = str(((s.get("scene") or {}).get("mesh") or {}).get("source", ""))
    return RunAcoustics(frames, times[frames], F, B, closed, length, amin, tract, tract.config, shapes, source,
                        frame, n_f)


def _rewrite_history(directory: Path, extra: dict, units: dict) -> None:
    path = directory / "history.npz"
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(extra)
    if "meta" in arrays:
        meta = json.loads(str(arrays["meta"]))
        meta["series"] = sorted(set(meta.get("series", [])) | set(extra))
        meta.setdefault("units", {}).update(units)
        arrays["meta"] = np.array(json.dumps(meta))
    # the run's own atomic writer: the umask's file mode, an OutputWriteError naming the file
    atomic_write(path, lambda fh: np.savez(fh, **arrays))


def summary_entry(res: RunAcoustics, frame: int) -> dict:
    """The ``acoustics`` entry of summary.json for the frame ``frame`` of ``res``."""
    j = int(np.flatnonzero(res.frames == frame)[0])
    sh = res.shapes[frame]
    first = res.shapes.get(int(res.frames[0]))
    out = {"frame": int(frame), "time_s": float(res.times[j]),
           "formants_hz": sh.formants.to_dict()["frequencies_hz"],
           "bandwidths_hz": sh.formants.to_dict()["bandwidths_hz"],
           "closed": bool(sh.area_function.closed),
           "area_function": sh.area_function.to_dict()}
    if first is not None:
        out["initial_formants_hz"] = first.formants.to_dict()["frequencies_hz"]
    cfg = res.config.to_dict()
    out["config"] = {k: v for k, v in cfg.items() if k != "acoustics"}
    out["config"]["tube_acoustics"] = cfg["acoustics"]
    return out


def write_run_acoustics(result_dir, config: TractConfig | None = None, plot: bool = True) -> dict:
    """Compute every frame's formants and write them (module docstring). Returns the summary entry."""
    from ..output import read_summary, write_json_atomic

    d = Path(result_dir)
    res = analyse(d, config=config)
    frame = res.frame
    extra = {"acoustics_formants": res.formants, "acoustics_bandwidths": res.bandwidths,
             "acoustics_closure": res.closed.astype(np.float64), "acoustics_tract_length": res.tract_length,
             "acoustics_min_area": res.min_area}
    _rewrite_history(d, extra, SERIES)
    entry = summary_entry(res, frame)
    if plot:
        from ._plot import plot_acoustics

        shapes = [("initial", res.shapes[int(res.frames[0])])]
        if frame != int(res.frames[0]):
            shapes.append((f"t = {res.times[frame]:.3g} s", res.shapes[frame]))
        entry["plot"] = Path(plot_acoustics(res.tract, shapes, d / "acoustics.png",
                                            title=d.name)).name
    summary = read_summary(d)
    summary["acoustics"] = entry
    write_json_atomic(d / "summary.json", summary)
    return entry


def formants_report(result_dir, frame: int | None = None) -> dict:
    """What ``tongue-sim formants`` prints: the formants of one frame of a result directory.

    Keys: result_dir, source, frame, n_frames, time_s, frequencies_hz / formants_hz, bandwidths_hz
    (lists, None when missing), closed, tract_length_m, min_area_m2, initial_formants_hz,
    area_function (dict).
    """
    res = analyse(result_dir, frame=frame, all_frames=False)
    k = res.frame
    sh = res.shapes[k]
    j = int(np.flatnonzero(res.frames == k)[0])
    fd = sh.formants.to_dict()
    return {"result_dir": str(result_dir), "source": res.source, "frame": k, "n_frames": res.n_stored,
            "time_s": float(res.times[j]), "formants_hz": fd["frequencies_hz"], "bandwidths_hz": fd["bandwidths_hz"],
            "closed": bool(sh.area_function.closed), "tract_length_m": sh.area_function.tract_length,
            "min_area_m2": sh.area_function.min_area,
            "initial_formants_hz": res.shapes[0].formants.to_dict()["frequencies_hz"] if 0 in res.shapes else None,
            "area_function": sh.area_function.to_dict()}
