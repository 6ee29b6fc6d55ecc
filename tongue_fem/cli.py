"""``tongue-sim``: run a scene, describe the model it builds, plot a result folder.

    tongue-sim run SCENE [--output DIR] [--duration S] [--set section.key=value ...] [--overwrite] [--quiet]
    tongue-sim run SCENE --resume DIR [--duration S] [--set ...]     (continue a stopped run from its checkpoint)
    tongue-sim info SCENE [--json] [--set ...]
    tongue-sim plot RESULT_DIR [RESULT_DIR ...]
    tongue-sim fetch icp [--retries N]
    tongue-sim formants RESULT_DIR [--frame K] [--json]
    tongue-sim sweep SCENE --grid KEY=V1,V2,... [--grid ...] [--zip] [--scheduler local|ADDRESS] -o DIR
    tongue-sim solve-commands SCENE [--target initial|FILE] [--muscles GGP,MH,...] [--per-bundle] [-o DIR] [--verify]
    tongue-sim unload SCENE [--head supine|upright|DEGREES] [--set ...] -o DIR [--acceleration anderson|aitken|none]

Exit codes: 0 the run finished ("ok"); 1 it stopped early (unstable, inverted, error such as a full
disk: the files written so far stay readable, summary.json says why); 2 bad input (scene, mesh or
anatomy error, an unusable output folder, a dt above the stability limit, a failed fetch, a
checkpoint that is missing, damaged or of another scene); 143 terminated by SIGTERM, 129 by SIGHUP,
130 interrupted by SIGINT (Ctrl-C).

Signals (``tongue-sim run``): SIGTERM, SIGHUP and SIGINT stop a run cleanly. The run finishes the
step it is in, records a frame there, writes checkpoint.pkl, history.npz and summary.json (status
"terminated" for SIGTERM / SIGHUP, "interrupted" for SIGINT, the message naming the signal, the
step and the simulated time) and exits 128 + the signal number; ``--resume DIR`` continues it. A
second signal stops at once (the summary says so). The handlers exist only while ``tongue-sim run``
runs (tongue_fem.signals); the library installs none.
"""
from __future__ import annotations

import argparse
import json
import os
import sys


class _Progress:
    """A one-line progress bar on stderr: simulated time, steps/s, ETA."""

    def __init__(self, stream=sys.stderr, width=28):
        self.stream, self.width = stream, width
        self.tty = stream.isatty()
        self._last = -1.0

    def __call__(self, t, duration, steps, wall):
        frac = min(max(t / duration, 0.0), 1.0) if duration > 0 else 1.0
        if not self.tty and frac - self._last < 0.1 and frac < 1.0:
            return
        self._last = frac
        rate = steps / wall if wall > 0 else 0.0
        eta = wall * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(self.width * frac) + "-" * (self.width - int(self.width * frac))
        line = f"[{bar}] t = {t:.4f}/{duration:.4f} s  {steps} steps  {rate:,.0f} steps/s  ETA {eta:5.1f} s"
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self):
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _print_summary(s: dict, directory, out=sys.stdout) -> None:
    w = out.write
    w(f"status        {s.get('status')}  {s.get('message', '')}\n")
    ne = s.get("n_elements", {})
    w(f"model         {s.get('n_nodes')} nodes, {ne.get('hex8', 0)} hex8 + {ne.get('tet4', 0)} tet4, "
      f"mass {1e3 * s.get('mass_kg', 0):.1f} g\n")
    if s.get("steps") is not None:
        explicit = s.get("integrator") == "central_difference"
        lim = f"stable limit {s.get('dt_limit', 0):.3g} s" if explicit else f"{s.get('integrator')}"
        dt, lo, hi = s.get("dt", 0), s.get("dt_min"), s.get("dt_max")
        size = f"{dt:.3g} s ({lim})" if lo is None or hi is None or f"{lo:.3g}" == f"{hi:.3g}" \
            else f"{lo:.3g}-{hi:.3g} s (last {dt:.3g} s; {lim})"
        w(f"time          {s.get('simulated_time', 0):.4f} s simulated in {s.get('steps')} steps of "
          f"{size}, wall {s.get('wall_time_s', 0):.2f} s\n")
        w(f"displacement  max {1e3 * (s.get('max_displacement_m') or 0):.2f} mm, final {1e3 * (s.get('final_displacement_m') or 0):.2f} mm\n")
    nw = s.get("newton") or {}
    if nw:
        cuts = nw.get("step_cuts", 0)
        it, nf = nw.get("iterations", 0), nw.get("factorizations", 0)
        w(f"newton        {it} iteration{'s' if it != 1 else ''}, {nf} factorisation{'s' if nf != 1 else ''}"
          + (f", {cuts} step cut{'s' if cuts > 1 else ''} (a failed step taken again as two half steps)" if cuts else "")
          + "\n")
    en = s.get("energy") or {}
    if en:
        w("energy [J]    " + ", ".join(f"{k} {v:.3g}" for k, v in en.items() if v is not None) + "\n")
    mus = s.get("muscles") or {}
    groups = {k: v for k, v in mus.items() if "bundles" in v or "_" not in k}
    if groups:
        w("muscles [N]   " + ", ".join(f"{k} max {v['max_force_N']:.3g}" for k, v in groups.items()) + "\n")
    for pair, c in (s.get("contact") or {}).items():
        held = c.get("final_held_off_force_N") or 0.0
        w(f"contact       {pair}: max penetration {1e3 * (c.get('max_penetration_m') or 0):.3f} mm, "
          f"max force {c.get('max_force_N') or 0:.3g} N"
          + (f"; at the end {held:.3g} N pushes nodes from more than FTOLN outside the target "
             "([contact] al_release = true releases them)" if held > 0 else "") + "\n")
    if directory is not None:
        w(f"output        {directory}/ (summary.json, history.npz, contour.png)\n")


def _fetch(args) -> int:
    from .datasets import fetch_icp

    rep = fetch_icp(retries=args.retries,
                    progress=lambda name, k, n: print(f"downloading {name} ({k}/{n})", file=sys.stderr))
    if rep.downloaded:
        print(f"ICP model in {rep.path}: {len(rep.downloaded)} file(s) downloaded from {rep.base_url}, "
              f"{len(rep.cached)} already there")
    else:
        print(f"ICP model in {rep.path}: already fetched and checked, nothing downloaded")
    print('use it with  [mesh] source = "icp"  or  --set mesh.source=icp\n')
    print(rep.citation)
    return 0


UNLOAD_DESCRIPTION = """Unload an imaged mesh: find the stress-free shape X0 whose static equilibrium under the
imaging loads (gravity in the imaging head orientation, the hyoid's springs, contact, the
scene's muscle commands as tone: --passive for none) is the scene's mesh
(tongue_fem.prestress.unload). Writes into -o DIR: reference.npz (X0; name it in a
scene as [mesh] reference = "DIR/reference.npz"), unload.json (status, iterations, residuals,
history) and contour.png. Exit 1 when the unloading stops (unload.json and last_iterate.npz say
why and keep what was computed), 2 for bad input.
"""


def _unload(args) -> int:
    from .errors import UnloadError
    from .prestress import unload
    from .prestress.files import unload_folder, write_unload

    def show(e):
        if not args.quiet:
            print(f"iteration {e['iteration']:3d}  max |x(X0) - X_img| = {e['residual_max_mm']:.3e} mm  "
                  f"(Newton {e['newton_iterations']}, {e['step']}"
                  f"{'' if e['relaxation'] == 1.0 else ', relaxed x%g' % e['relaxation']}, {e['wall_s']:.2f} s)",
                  file=sys.stderr)

    from .signals import stop_on_signals

    with unload_folder(args.output, args.overwrite), stop_on_signals() as stop:  # SIGTERM / SIGHUP / SIGINT
        try:
            res = unload(args.scene, head=args.head, overrides=args.overrides or None, tolerance=1e-3 * args.tolerance,
                         max_iterations=args.max_iterations, acceleration=args.acceleration, passive=args.passive,
                         contact=args.contact, progress=show, stop=stop)
        except UnloadError as exc:
            stop.finishing()  # the files below are written whatever signal comes now
            if exc.result is not None:
                files = write_unload(exc.result, args.output)
                print(f"files         {', '.join(sorted(files.values()))}")
            print(f"tongue-sim: unload stopped ({exc.result.status if exc.result else exc.status}): {exc}",
                  file=sys.stderr)
            return stop.exit_code if stop.is_set() else 1
        stop.finishing()
        files = write_unload(res, args.output)
    s = res.summary()
    print(f"status        {s['status']}  {s['message']}")
    print(f"imaging       head pitch {s['head_pitch_deg']} deg, gravity {s['gravity_m_s2']} m/s^2")
    print(f"correction    max |X0 - X_img| = {s['max_correction_mm']:.4g} mm (naive sag {s['sag_max_mm']:.4g} mm)")
    print(f"wall          {s['wall_s']:.2f} s, {s['iterations']} iteration(s), acceleration {s['acceleration']}")
    print(f"output        {', '.join(sorted(files.values()))}")
    print(f'use it with   [mesh] reference = "{files["reference"]}"  (a path relative to the scene file)')
    return 0


def _formants(result_dir, frame) -> dict:
    from .acoustics.run_analysis import formants_report

    return formants_report(result_dir, frame)


def _print_formants(d: dict, out=None) -> None:
    w = (out or sys.stdout).write
    w(f"run           {d['result_dir']}  ({d['source']})\n")
    w(f"frame         {d['frame']} of {d['n_frames']}, t = {d['time_s']:.4g} s\n")
    closed = "yes" if d["closed"] else "no"
    w(f"tract         {100 * d['tract_length_m']:.2f} cm, smallest area {1e4 * d['min_area_m2']:.3f} cm^2, closed: {closed}\n")
    names = [f"F{i + 1}" for i in range(len(d["formants_hz"]))]
    fmt = lambda v: "   -  " if v is None else f"{v:6.0f}"  # noqa: E731
    w("              " + " ".join(f"{n:>6}" for n in names) + "\n")
    w("formant [Hz]  " + " ".join(fmt(v) for v in d["formants_hz"]) + "\n")
    w("bandwidth[Hz] " + " ".join(fmt(v) for v in d["bandwidths_hz"]) + "\n")
    if d.get("initial_formants_hz") is not None and d["frame"] != 0:
        w("initial [Hz]  " + " ".join(fmt(v) for v in d["initial_formants_hz"]) + "\n")


RUN_DESCRIPTION = """Run a scene and write its results into the output folder (--output, else the scene's
[output] directory, else results/<scene name>): summary.json, history.npz, contour.png, frames/.

The output folder is locked while the run writes into it: a second run into the same folder is
refused (exit 2, naming the other run's pid); a lock left by a killed run is taken over. A folder
that already holds a run's results is refused unless --overwrite is given, which deletes exactly
those files (summary.json, history.npz, frames.pvd, frames/frame_*.vtu, contour/forces/energy/acoustics.png,
checkpoint.pkl) before the run starts, so nothing of the earlier run survives into the new one;
other files in the folder are left alone.

Restart files: SIGTERM, SIGHUP and Ctrl-C stop the run at the end of its current step with a
checkpoint (checkpoint.pkl; [output] checkpoint_every = S also writes one every S simulated
seconds). `tongue-sim run SCENE --resume DIR` continues that run in DIR with the same numbers as an
uninterrupted run; give the same scene and --set / --duration options (a different scene key is
refused, exit 2, naming it). Checkpoints are pickles: resume only from your own runs' files.
Exit codes: 143 SIGTERM, 129 SIGHUP, 130 SIGINT.
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tongue-sim", description="3D finite-element tongue biomechanics")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene file", description=RUN_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("scene")
    r.add_argument("--output", "-o", help="output folder (default: [output] directory)")
    r.add_argument("--duration", type=float, help="simulated time [s] (overrides [scene] duration)")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scene key, e.g. --set gravity.head=supine (repeatable)")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the results of an earlier run in the output folder (without it such a folder is refused)")
    r.add_argument("--resume", metavar="DIR",
                   help="continue the stopped run in DIR from its checkpoint.pkl (same scene and options)")
    r.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    i = sub.add_parser("info", help="describe the model a scene builds, without running it")
    i.add_argument("scene")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    pl = sub.add_parser("plot", help="plot contours, forces and energies of result folders")
    pl.add_argument("results", nargs="+")
    pl.add_argument("--output", "-o", help="comparison figure path when several folders are given")
    fe = sub.add_parser("fetch", help="download a data set into the user cache (icp: the ICP tongue model)")
    fe.add_argument("dataset", choices=["icp"])
    fe.add_argument("--retries", type=int, default=2, help="further attempts per file (default 2)")
    fm = sub.add_parser("formants", help="formants F1-F4 and bandwidths of a run's frame (tongue_fem.acoustics)")
    fm.add_argument("result")
    fm.add_argument("--frame", type=int, default=None,
                    help="frame index in history.npz (negative: from the end; default: the last finite frame)")
    fm.add_argument("--json", action="store_true", help="print JSON")
    from .inverse.cli import add_parser as add_inverse_parser
    un = sub.add_parser("unload", help="the stress-free shape of an imaged mesh (tongue_fem.prestress)",
                        description=UNLOAD_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    un.add_argument("scene")
    un.add_argument("--head", default=None,
                    help="imaging head orientation: supine | upright | prone | head_down | pitch in degrees "
                         "(default: the scene's [gravity])")
    un.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    un.add_argument("--output", "-o", required=True, help="output folder")
    un.add_argument("--acceleration", choices=["anderson", "aitken", "none"], default="anderson",
                    help="fixed-point acceleration (default anderson; none: Sellier's plain iteration)")
    un.add_argument("--tolerance", type=float, default=1e-3, metavar="MM",
                    help="max |x(X0) - X_img| to reach [mm] (default 1e-3)")
    un.add_argument("--max-iterations", type=int, default=60)
    un.add_argument("--passive", action="store_true", help="unload a scene with [muscles] as passive tissue (default: its commands act as tone)")
    un.add_argument("--contact", choices=["auto", "rounds", "penalty"], default="auto",
                    help="contact in the static solves: augmented-Lagrangian rounds, or the penalty alone (auto: "
                         "rounds unless the imaged mesh penetrates a target deeper than FTOLN)")
    un.add_argument("--overwrite", action="store_true", help="replace an earlier unloading's files in the folder")
    un.add_argument("--quiet", "-q", action="store_true", help="no per-iteration lines")
    from .sweep.cli import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    add_inverse_parser(sub)
    args = p.parse_args(argv)
    if args.cmd == "sweep":  # its own exit codes: tongue_fem/sweep/cli.py
        from .sweep.cli import main as sweep_main

        return sweep_main(args)
    if args.cmd == "solve-commands":  # its own exit codes: tongue_fem/inverse/cli.py
        from .inverse.cli import main as inverse_main

        return inverse_main(args)

    from .errors import InputError, SimulationError
    from .safe_files import OutputWriteError

    bad_input = (InputError, FileNotFoundError)  # DatasetError, ResultFileError, OutputDirError are InputErrors
    try:
        if args.cmd == "fetch":
            return _fetch(args)
        if args.cmd == "unload":
            return _unload(args)
        if args.cmd == "info":
            from .run import info

            d = info(args.scene, args.overrides or None)
            if args.json:
                print(json.dumps(d, indent=2))
            else:
                for k, v in d.items():
                    if isinstance(v, dict) and len(v) > 6:
                        print(f"{k}:")
                        for kk, vv in v.items():
                            print(f"  {kk}: {vv}")
                    else:
                        print(f"{k}: {v}")
            return 0
        if args.cmd == "plot":
            from .plotting import plot_comparison, plot_result

            for d in args.results:
                for path in plot_result(d):
                    print(path)
            if len(args.results) > 1:
                out = args.output or "comparison.png"
                plot_comparison(args.results, path=out)
                print(out)
            return 0
        if args.cmd == "formants":
            try:
                d = _formants(args.result, args.frame)
            except ValueError as exc:
                print(f"tongue-sim: error: {exc}", file=sys.stderr)
                return 2
            if args.json:
                from .output import to_jsonable

                print(json.dumps(to_jsonable(d), indent=2))
            else:
                _print_formants(d)
            return 0
        from .run import run_scene
        from .signals import stop_on_signals

        output = args.output
        if args.resume is not None:
            if output is not None and output != args.resume:
                print(f"tongue-sim: error: --resume {args.resume} continues the run in that folder; "
                      f"--output {output} names another", file=sys.stderr)
                return 2
            output = args.resume
        prog = None if args.quiet else _Progress()
        try:
            with stop_on_signals() as stop:   # SIGTERM / SIGHUP / SIGINT: a clean stop (tongue_fem.signals)
                res = run_scene(args.scene, output=output, duration=args.duration, overrides=args.overrides or None,
                                progress=prog, overwrite=args.overwrite, stop=stop, resume=args.resume is not None)
        finally:
            if prog is not None:
                prog.close()
        _print_summary(res.summary, res.directory)
        if res.status == "ok":
            return 0
        print(f"tongue-sim: {res.status}: {res.message}", file=sys.stderr)
        if stop.is_set() and res.status == stop.status:
            return stop.exit_code
        return 2 if res.summary.get("input_error") else 1
    except OutputWriteError as exc:  # the summary itself could not be written (a full disk)
        print(f"tongue-sim: error: {exc}", file=sys.stderr)
        return 1
    except bad_input as exc:
        print(f"tongue-sim: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"tongue-sim: {exc.status}: {exc}", file=sys.stderr)
        return 1 if exc.status != "error" else 2
    except KeyboardInterrupt as exc:
        from .signals import SignalInterrupt, exit_code

        if isinstance(exc, SignalInterrupt):
            print(f"tongue-sim: {exc.describe()}; the files written so far are kept", file=sys.stderr)
            return exit_code(exc.signum)
        print("tongue-sim: interrupted; the files written so far are kept", file=sys.stderr)
        return 130


FAST_EXIT_ENV = "TONGUE_FEM_FAST_EXIT"


def entry() -> None:
    """The ``tongue-sim`` console script (``[project.scripts]``): ``sys.exit(main())``, except that a
    ``run`` which returned ends the process by :func:`_fast_exit`.

    When ``run`` has returned, its files are written and closed and its summary is printed; what
    the interpreter would still do is run the exit handlers and then tear down its modules, which
    with numba, SciPy and matplotlib loaded takes ~0.3-0.45 s (issue 16: the whole preview run of
    the ICP Figure 5 scene, min of 8 runs, 2.63 -> 2.19 s wall). ``TONGUE_FEM_FAST_EXIT=0`` keeps
    the normal exit; so does any other thread still running.
    """
    argv = sys.argv[1:]
    rc = main(argv)
    if argv[:1] == ["run"] and os.environ.get(FAST_EXIT_ENV, "1").strip().lower() not in ("0", "off", "no", "false"):
        _fast_exit(rc)
    sys.exit(rc)


def _flush_streams() -> bool:
    """Flush stdout and stderr; False when one is closed or broken."""
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):
        return False
    return True


def _fast_exit(rc: int) -> None:
    """Run the exit handlers (atexit: logging's shutdown among them), flush the standard streams
    and end the process with os._exit(rc), skipping the teardown of the modules. Returns (the
    caller then exits normally) when another thread is alive, the interpreter has no
    ``atexit._run_exitfuncs`` or a stream cannot be flushed: the streams are flushed before the
    handlers run, so that the normal exit never runs them a second time. When the flush after
    the handlers (of what they wrote) fails, the status is 120, as the interpreter's own exit gives."""
    import atexit
    import threading

    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)
    if run_exitfuncs is None or threading.active_count() > 1:
        return
    if not _flush_streams():  # a closed or broken stream: the normal exit reports it
        return
    run_exitfuncs()
    ok = _flush_streams()
    os._exit(int(rc or 0) if ok else 120)


if __name__ == "__main__":
    entry()
