"""scripts/gershgorin_paper_verdicts.py judges what it is meant to: a verdict, a "grows" flag, a force
or a contour that differs between the two bounds fails its threshold (T1 or T2), equal ones pass.

The reproduction's own analysis (reproduce_report) is replaced by a small stand-in, so that the test
exercises the script's comparison alone, on synthetic runs, in milliseconds."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def gv():
    spec = importlib.util.spec_from_file_location("gershgorin_paper_verdicts", ROOT / "scripts" / "gershgorin_paper_verdicts.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("gershgorin_paper_verdicts", mod)
    spec.loader.exec_module(mod)
    return mod


def _stand_in(changed=None):
    """reproduce_report's functions as the judge calls them: a run grows when its status says so."""
    def _grow(r, th):
        return {"grows": r["status"] != "ok", "growth": 2.0 if r["status"] != "ok" else 1.0, "rms_N": 0.0}

    def _dynamic(G, c, beta):
        es = [G.get(f"c{c}_beta{beta:g}_{m}") for m in ("auto", "half", "be1ms")]
        es = [e for e in es if e is not None]
        if not es:
            return None, ""
        n = sum(e["grows"] for e in es)
        return ("unstable" if n == len(es) else "stable" if n == 0 else "dt-dependent"), ""

    return SimpleNamespace(_grow=_grow, _dynamic=_dynamic,
                           explicit_table=lambda R, th, paper: {"changed_verdicts": dict(changed or {})},
                           _force=lambda r, g: r["force"][g], _cd=lambda r: r["cd"])


def _run(name, kind, status="ok", dt=1e-4, bound=None, model="stability", **extra):
    r = {"name": name, "kind": kind, "model": model, "status": status, "wall_s": 1.0,
         "summary": {"dt": dt, "dt_min": dt, "steps": 10}, **extra}
    if bound:
        r["bound"] = bound
    return r


def _runs(gersh_status="ok", gersh_force=1.0, gersh_cd=(0.5, 1.5)):
    shared = [_run("c112_beta0.7_be1ms", "gain"),
              _run("fig5_upright", "figure", model="icp", force={"GGP": 1.0, "MH": 3.0}, cd=(0.5, 1.5))]
    runs = []
    for b, dt in (("element", 1e-4), ("gershgorin", 1.6e-4)):
        st = gersh_status if b == "gershgorin" else "ok"
        runs += [_run("c112_beta0.7_auto", "gain", st, dt, b), _run("c112_beta0.7_half", "gain", "ok", dt / 2, b),
                 _run("delay_10ms", "delay", "ok", dt, b, delay_ms=10)]
        f = gersh_force if b == "gershgorin" else 1.0
        cd = gersh_cd if b == "gershgorin" else (0.5, 1.5)
        runs.append(_run("fig5_upright_cd", "explicit", "ok", dt, b, model="icp", force={"GGP": f, "MH": 3.0 * f}, cd=cd))
    return shared, runs


def test_equal_runs_meet_both_thresholds_and_count_the_steps_that_differ(gv):
    shared, runs = _runs()
    j = gv.judge(_stand_in(), {}, {}, shared, runs)
    assert j["stability"]["T1_met"] and j["T2_met"]
    assert j["stability"]["runs_compared"] == 3 and j["stability"]["runs_with_different_steps"] == 3
    head = j["explicit"]["icp"]["heads"][0]
    assert head["within"] and head["force_rel_diff"] == {"GGP": 0.0, "MH": 0.0}


def test_a_run_that_grows_with_one_bound_only_fails_T1(gv):
    shared, runs = _runs(gersh_status="unstable")
    j = gv.judge(_stand_in(), {}, {}, shared, runs)
    assert not j["stability"]["T1_met"]
    row = j["stability"]["gain"][0]
    assert row["word"] == {"element": "stable", "gershgorin": "dt-dependent"} and not row["same"]


@pytest.mark.parametrize("force, cd", [(1.03, (0.5, 1.5)), (1.0, (0.56, 1.5)), (1.0, (0.5, 1.44))])
def test_a_force_beyond_2_percent_or_a_contour_beyond_50_um_fails_T2(gv, force, cd):
    shared, runs = _runs(gersh_force=force, gersh_cd=cd)
    j = gv.judge(_stand_in(), {}, {}, shared, runs)
    assert j["stability"]["T1_met"] and not j["T2_met"]


def test_a_changed_figure5_verdict_fails_T2_even_with_equal_numbers(gv):
    shared, runs = _runs()
    j = gv.judge(_stand_in(changed={"Fig 5 upright": ["reproduced", "partly"]}), {}, {}, shared, runs)
    assert not j["T2_met"]
