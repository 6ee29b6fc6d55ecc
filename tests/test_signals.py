"""Stop requests and signal handlers (tongue_fem.signals): the library installs no handler, the
CLI's handlers are restored afterwards, a first signal waits for the end of the step, a second
does not, and nothing interrupts the writing of the outcome."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from tongue_fem import run_scene
from tongue_fem.signals import SignalInterrupt, StopRequest, exit_code, stop_on_signals

ROOT = Path(__file__).resolve().parents[1]
BOX = {
    "scene": {"name": "box", "duration": 0.01},
    "mesh": {"source": "builtin:box", "size": [0.02, 0.01, 0.01], "divisions": [4, 2, 2]},
    "material": {"model": "neo_hookean", "c10": 2.0e4, "bulk_modulus": 2.0e5},
    "fixed": [{"nodes": "x <= 0.0"}],
    "output": {"every": 0.001, "contour": False},
}


def test_importing_and_running_installs_no_signal_handler(tmp_path):
    code = (
        "import signal, sys\n"
        "sigs = [signal.SIGTERM, signal.SIGHUP, signal.SIGINT]\n"
        "before = [signal.getsignal(s) for s in sigs]\n"
        "import tongue_fem, tongue_fem.run, tongue_fem.cli, tongue_fem.signals, tongue_fem.checkpoint\n"
        "from tongue_fem import run_scene\n"
        "seen = []\n"
        "scene = {'scene': {'duration': 0.002}, 'mesh': {'source': 'builtin:box', 'divisions': [2, 1, 1]},\n"
        "         'fixed': [{'nodes': 'x <= 0.0'}], 'output': {'every': 0.001, 'contour': False}}\n"
        "look = lambda sim, st: seen.append([signal.getsignal(s) for s in sigs])\n"
        "res = run_scene(scene, output=sys.argv[1], callbacks=[look])\n"
        "assert res.status == 'ok', res.message\n"
        "assert [signal.getsignal(s) for s in sigs] == before and all(x == before for x in seen), (before, seen)\n"
    )
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path / "o")], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert p.returncode == 0, p.stderr


def test_stop_on_signals_installs_for_the_block_and_restores_the_previous_handlers():
    def mine(signum, frame):
        pass

    old = signal.signal(signal.SIGTERM, mine)
    int_before = signal.getsignal(signal.SIGINT)  # default_int_handler, or SIG_IGN in a background job
    try:
        with pytest.raises(RuntimeError):
            with stop_on_signals() as stop:
                for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
                    assert signal.getsignal(s) == stop.handle
                raise RuntimeError("the block fails")
        assert signal.getsignal(signal.SIGTERM) is mine
        assert signal.getsignal(signal.SIGINT) is int_before
    finally:
        signal.signal(signal.SIGTERM, old)


def test_first_signal_sets_the_request_a_second_raises_none_raises_while_finishing():
    stop = StopRequest()
    stop.handle(signal.SIGHUP)
    assert stop.is_set() and stop.status == "terminated" and stop.exit_code == 129
    assert stop.describe() == "terminated by SIGHUP"
    with pytest.raises(SignalInterrupt) as ei:
        stop.handle(signal.SIGINT)
    assert isinstance(ei.value, KeyboardInterrupt) and ei.value.second
    assert ei.value.describe() == "interrupted at once by a second SIGINT (Ctrl-C)"
    assert stop.signum == signal.SIGHUP            # the first signal stays the one that stopped the run
    stop.finishing()
    stop.handle(signal.SIGTERM)                     # the outcome is being written: only recorded
    assert [exit_code(s) for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)] == [143, 129, 130]
    assert StopRequest().describe() == "interrupted by a stop request"


def test_a_threading_event_stops_run_scene_at_the_end_of_a_step(tmp_path):
    event = threading.Event()

    def cb(sim, state):
        if state.t >= 0.003:
            event.set()

    res = run_scene(BOX, output=tmp_path / "o", stop=event, callbacks=[cb])
    assert res.status == "interrupted"
    assert res.message.startswith(f"interrupted by a stop request at step {res.state.step}, t = {res.state.t:.6g} s")
    assert 0.003 <= res.state.t < 0.004 and res.history["time"][-1] == res.state.t
    with pytest.raises(TypeError, match="StopRequest or a threading.Event"):
        run_scene(BOX, output=tmp_path / "p", stop=True)


def test_a_stop_during_the_last_step_leaves_a_finished_run(tmp_path):
    stop = StopRequest()

    def cb(sim, state):
        if state.t >= 0.01 - 1e-9:
            stop.set(signal.SIGTERM)

    res = run_scene(BOX, output=tmp_path / "o", stop=stop, callbacks=[cb])
    assert res.status == "ok" and res.state.t == pytest.approx(0.01)
