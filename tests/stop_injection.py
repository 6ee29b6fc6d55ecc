"""Run ``tongue-sim`` with a failure injected, for tests/test_stop_outcomes.py.

    python tests/stop_injection.py KIND CLI-ARGS...

KIND: ``none``; ``error`` (a RuntimeError inside step 300, as a bug would raise); ``full_disk``
(every history.npz write after the first fails with ENOSPC); ``second_signal`` (the process sends
itself SIGTERM twice inside step 300: the second must not wait for the end of the step);
``signal_during_build`` (SIGTERM while the model is being built).
"""
from __future__ import annotations

import errno
import os
import signal
import sys


def inject(kind: str) -> None:
    from tongue_fem import simulation

    check = simulation.Simulation._check
    if kind == "error":
        def failing(self, s, integ, **kw):
            if s.step == 300:
                raise RuntimeError("injected failure inside step 300")
            return check(self, s, integ, **kw)

        simulation.Simulation._check = failing
    elif kind == "second_signal":
        def signalled(self, s, integ, **kw):
            if s.step == 300:
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGTERM)
            return check(self, s, integ, **kw)

        simulation.Simulation._check = signalled
    elif kind == "full_disk":
        from tongue_fem import output

        real, calls = output.np.savez, [0]

        def savez(fh, **arrays):
            calls[0] += 1
            if calls[0] > 1:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return real(fh, **arrays)

        output.np.savez = savez
    elif kind == "signal_during_build":
        from tongue_fem import run

        build = run.build_model

        def signalled_build(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)
            return build(*args, **kwargs)

        run.build_model = signalled_build
    elif kind != "none":
        raise SystemExit(f"unknown injection {kind!r}")


if __name__ == "__main__":
    inject(sys.argv[1])
    from tongue_fem.cli import main

    sys.exit(main(sys.argv[2:]))
