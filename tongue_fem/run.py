"""Library entry points that do what the CLI does: :func:`run_scene` and :func:`info`."""
from __future__ import annotations

import time as _time
from pathlib import Path

import numpy as np

from .build import Built, build_model
from .errors import OutputWriteError, SimulationError
from .output_lock import OutputFolder
from .overrides import run_overrides
from .scene import SceneConfig, load_scene
from .signals import SignalInterrupt, as_stop_request
from .simulation import Result, Simulation


def _n_elements(mesh) -> dict:
    return {"hex8": mesh.n_cells("hex8"), "tet4": mesh.n_cells("tet4")}


def _volume(built: Built) -> float:
    return float(sum(b.volume0.sum() for b in built.model.blocks))


def info(scene, overrides=None) -> dict:
    """The built model without running it (what ``tongue-sim info --json`` prints).

    Keys: n_nodes, n_elements {hex8, tet4}, mass_kg, volume_m3 (deformable cells), muscles {name:
    {n_elements, n_fibers, rho_N}}, node_sets {name: n}, contact {pair: {n_faces, n_nodes}},
    stable_dt_s (and what sets it), n_fixed_nodes, rigid_bodies, components, added_mass_kg,
    initial_penetration {pair: {mode, n_penetrating, max_penetration_m, n_moved, max_move_m}}; with a
    [mesh] reference, reference {file, max_correction_mm = max |X0 - X|}.
    """
    built = scene if isinstance(scene, Built) else build_model(scene, overrides)
    m = built.model
    integ = built.integrator
    control = m.passive_control()
    state = m.initial_state()
    if m.controller is not None:
        m.controller.update(m, state, control)
    dt, src, idx = integ.stable_dt(control, state)
    out = {
        "scene": built.config["scene"]["name"],
        "source": built.config["mesh"]["source"],
        "n_nodes": m.n_nodes,
        "n_elements": _n_elements(m.mesh),
        "formulation": {b.cell_type: b.formulation for b in m.blocks},
        "mass_kg": m.total_mass(),
        "added_mass_kg": m.added_mass,
        "volume_m3": _volume(built),
        "n_fixed_nodes": int(m.fixed.sum()),
        "rigid_bodies": {rb.name: {"n_nodes": int(len(rb.nodes)), "mass_kg": rb.mass} for rb in m.rigid_bodies},
        "components": [c.name for c in m.components],
        "muscles": {},
        "node_sets": {k: int(len(v)) for k, v in m.mesh.node_sets.items()},
        "contact": {},
        "stable_dt_s": float(dt),
        "stable_dt_set_by": {"element": f"element {idx}", "gershgorin": f"gershgorin bound, node {idx}"}.get(src, src),
        "integrator": integ.name,
        "initial_penetration": built.report.get("initial_penetration", {}),
    }
    if m.reference is not None:  # [mesh] reference: a stress-free shape other than the mesh's (tongue_fem.prestress)
        out["reference"] = {"file": built.config["mesh"]["reference"],
                            "max_correction_mm": 1e3 * float(np.linalg.norm(m.reference - m.X, axis=1).max())}
    for mu in m.muscles:
        out["muscles"][mu.name] = {"group": mu.group, "n_elements": int(len(mu.cells)), "n_fibers": int(mu.n_fibers),
                                   "rho_N": float(mu.rho)}
    for c in m.components:
        if c.name == "contact":
            for p in c.pairs:
                out["contact"][p.name] = {"n_faces": int(p.target.n_faces), "n_nodes": int(len(p.nodes))}
    return out


def _muscle_summary(model, hist) -> dict:
    if not model.muscles or "muscle_force" not in hist or not len(hist["muscle_force"]):
        return {}
    F = np.asarray(hist["muscle_force"], float)  # (frames, n_muscles)
    out = {}
    for i, mu in enumerate(model.muscles):
        out[mu.name] = {"max_force_N": float(np.nanmax(F[:, i])), "final_force_N": float(F[-1, i])}
    groups = {}
    for i, mu in enumerate(model.muscles):
        groups.setdefault(mu.group, []).append(i)
    for g, idx in groups.items():
        if len(idx) > 1 or g not in out:
            s = F[:, idx].sum(1)
            out[g] = {"max_force_N": float(np.nanmax(s)), "final_force_N": float(s[-1]), "bundles": [model.muscles[i].name for i in idx]}
    return out


def summarize(built: Built, sim: Simulation | None, status: str, message: str, wall: float) -> dict:
    m = built.model
    out = {
        "status": status, "message": message,
        "n_nodes": m.n_nodes, "n_elements": _n_elements(m.mesh), "mass_kg": m.total_mass(),
        "added_mass_kg": m.added_mass, "volume_m3": _volume(built),
        "integrator": built.integrator.name, "wall_time_s": wall,
        "initial_penetration": built.report.get("initial_penetration", {}),
    }
    if sim is None:
        return out
    st = sim.state
    disp = np.linalg.norm(st.x - m.X, axis=1)
    hist = sim.history
    energy = {}
    for k, v in hist.items():
        if k.startswith("energy_") and k != "energy_time" and len(v):
            energy[k[7:]] = float(v[-1])
    out.update({
        "steps": sim.steps_taken, "dt": sim.dt, "dt_min": sim.dt_min, "dt_max": sim.dt_max, "dt_limit": sim.dt_limit,
        "dt_limit_set_by": sim.dt_set_by,
        "simulated_time": st.t,
        "max_displacement_m": max(sim.max_displacement, float(disp.max()) if np.isfinite(disp).all() else np.nan),
        "final_displacement_m": float(disp.max()),
        "energy": energy,
        "muscles": _muscle_summary(m, hist),
        "contact": {},
        "steps_per_second": sim.steps_taken / wall if wall > 0 else None,
        "wall_s_per_simulated_s": wall / st.t if st.t > 0 else None,
    })
    memory = st.memory
    stats = getattr(getattr(memory, "integrator", None), "stats", None)
    if stats:  # an implicit integrator's Newton counters (step_cuts: failed steps retried as half steps)
        out["newton"] = {k: stats.get(k, 0) for k in ("iterations", "factorizations", "force_evaluations",
                                                      "line_search_cuts", "stale_rejections", "step_cuts")}
    for c in m.components:
        if c.name == "contact":
            out["contact"] = c.summary(memory)
    if m.controller is not None:
        out["controller"] = m.controller.summary(memory)
    return out


def run_scene(scene, output: str | Path | None = None, duration: float | None = None, overrides=None,
              progress=None, write: bool = True, callbacks=None, overwrite: bool = False, stop=None,
              resume: bool = False) -> Result:
    """Run a scene (path, dict or SceneConfig) as ``tongue-sim run`` does.

    Writes summary.json, history.npz, contour.png (and frames/*.vtu) in the output directory as the
    run goes, unless ``write`` is False; a scene with an ``[acoustics]`` section also gets the
    formants of every stored frame (history.npz ``acoustics_*``, summary ``acoustics``, acoustics.png). A run stopped by an instability, an inverted element, an
    exception or Ctrl-C leaves readable files and a summary whose ``status`` says why; the status
    is also in the returned :class:`Result` (KeyboardInterrupt is re-raised after writing, except
    the :class:`~tongue_fem.signals.SignalInterrupt` of a second signal: the ``stop`` request
    knows it).

    The output folder is locked for the run; one that already holds a run's results is refused
    unless ``overwrite`` is true, which deletes them first (:mod:`tongue_fem.output_lock`).

    ``stop`` (a :class:`~tongue_fem.signals.StopRequest` or ``threading.Event``) stops the run at
    the end of the step during which it is set: the run writes a checkpoint, its last frame and a
    summary with status "terminated" (SIGTERM, SIGHUP) or "interrupted". ``resume`` continues the
    run in ``output`` from its checkpoint (:mod:`tongue_fem.checkpoint`; CheckpointError when the
    checkpoint is missing, damaged or of another scene); ``[output] checkpoint_every`` adds
    periodic checkpoints.
    """
    ov = run_overrides(overrides, duration, output)
    cfg: SceneConfig = load_scene(scene, ov or None)
    stop = as_stop_request(stop)
    wall0 = _time.perf_counter()
    resume_from = None
    if resume:
        from .checkpoint import Resume

        resume_from = Resume(cfg["output"]["directory"], cfg, ov)   # refused before the build when it can be
    built = build_model(cfg)
    if not write:
        if resume:
            raise ValueError("run_scene: resume=True continues the files of an output folder; it needs write=True")
        return _run(cfg, built, wall0, progress, write, callbacks, stop, None, ov)
    with OutputFolder(cfg["output"]["directory"], overwrite=overwrite, resume=resume):
        if resume_from is not None:
            resume_from.load(built.model)
        return _run(cfg, built, wall0, progress, write, callbacks, stop, resume_from, ov)


def _run(cfg, built, wall0, progress, write, callbacks, stop=None, resume_from=None, overrides=()) -> Result:
    m = built.model
    directory = Path(cfg["output"]["directory"])
    writer = None
    if write:
        from .output import OutputWriter

        surfaces = built.anatomy.surfaces if built.anatomy is not None else {}
        writer = OutputWriter(directory, m.mesh, every=cfg["output"]["every"], vtu=cfg["output"]["vtu"],
                              scene=cfg.to_dict(), muscle_names=[mu.name for mu in m.muscles], surfaces=surfaces,
                              contour_cell_set=built.tongue_cell_set)
    checkpoints = None
    if writer is not None:  # restart files (tongue_fem.checkpoint)
        from .checkpoint import Checkpointer, run_identity

        checkpoints = Checkpointer(directory, cfg["output"]["checkpoint_every"], run_identity(cfg, overrides, m),
                                   writer, resume_from.next_checkpoint if resume_from is not None else None)
    sim = None
    status, message = "ok", ""
    interrupted = None
    refused = False
    try:
        hooks = dict(callbacks=list(callbacks or []), stop=stop, step_end=[checkpoints] if checkpoints else [])
        if resume_from is not None:
            sim = resume_from.simulation(built, writer, **hooks)
        else:
            sim = Simulation(m, built.integrator, built.settings, writer=writer, **hooks)
        sim.run(progress=progress)
        if sim.stopped:
            status = stop.status
            message = (checkpoints.stop_message(stop, sim.state, cfg.source) if checkpoints is not None
                       else f"{stop.describe()} at step {sim.state.step}, t = {sim.state.t:.6g} s")
        elif sim.stopped_by_callback:
            message = "stopped by callback"
    except SimulationError as exc:
        status, message = exc.status, str(exc)
        refused = sim is None  # refused before the first step (e.g. dt above the limit): bad input
    except OutputWriteError as exc:  # e.g. a full disk: the message names the file
        status, message = "error", str(exc)
    except SignalInterrupt as exc:  # a second signal: no wait for the end of the step (not re-raised: the
        status, message = exc.status, exc.describe()  # caller's StopRequest knows the signal)
        if sim is not None:
            message += f" during the step after step {sim.state.step}, t = {sim.state.t:.6g} s"
    except KeyboardInterrupt as exc:
        status, message, interrupted = "interrupted", "interrupted by the user (Ctrl-C)", exc
    except Exception as exc:  # keep what was written, say why
        status, message = "error", f"{type(exc).__name__}: {exc}"
        interrupted = exc
    if stop is not None:
        stop.finishing()   # from here on a signal never interrupts the writing of the outcome
    wall = _time.perf_counter() - wall0
    summary = summarize(built, sim, status, message, wall)
    if refused:
        summary["input_error"] = True
    if checkpoints is not None:
        summary["checkpoint"] = checkpoints.summary()
    if resume_from is not None:
        summary["resumed_from"] = resume_from.summary()
        if resume_from.warnings:
            summary["warnings"] = list(resume_from.warnings)
    if writer is not None:
        summary = writer.finalize(status, message, summary)
        status, message = summary["status"], summary["message"]  # a failed final write says so
        if cfg["output"]["contour"] and sim is not None and writer.write_failure is None:
            try:
                from .plotting import plot_result

                # the contour only: forces.png and energy.png (a quarter of the plotting time) are
                # drawn by `tongue-sim plot` when asked for
                plot_result(directory, which=("contour",))
            except Exception as exc:  # a plot must never lose the run
                summary = writer.add_warning(f"contour plot failed: {exc}")
        if cfg.has("acoustics") and sim is not None and writer.write_failure is None:  # formants of the stored frames (tongue_fem.acoustics)
            try:
                from .acoustics.run_analysis import write_run_acoustics

                summary["acoustics"] = write_run_acoustics(directory)
            except Exception as exc:  # the acoustics must never lose the run
                summary = writer.add_warning(f"acoustics failed: {type(exc).__name__}: {exc}")
    if checkpoints is not None and status == "ok":
        checkpoints.remove()   # a finished run has nothing to resume
    if interrupted is not None and isinstance(interrupted, KeyboardInterrupt):
        raise interrupted
    hist = {}
    if sim is not None:
        for k, v in sim.history.items():
            try:
                hist[k] = np.asarray(v)
            except ValueError:
                hist[k] = v
    res = Result(status, message, summary, hist, sim.state if sim else None, m, directory if write else None)
    res.built = built
    res.simulation = sim
    if status == "error" and interrupted is not None and not write:
        raise interrupted
    return res
