"""Plotting: contours in the ICP frame, histories, figures of a results directory (headless)."""
import sys

import numpy as np
import pytest

from tongue_fem.mesh import Mesh
from tongue_fem.mesh.generators import box_mesh
from tongue_fem.output import OutputWriter
from tongue_fem import plotting
from tongue_fem.plotting import (contours_2d, midsagittal_contours, plot_comparison, plot_contours,
                                 plot_history, plot_result, style_for, surface_contours_2d)


def tongue_like():
    """A centred box, with a 'tongue' cell set (x < 0.01) and a 'hyoid' set (the rest)."""
    size = np.array([0.04, 0.02, 0.03])
    m = box_mesh(size, (4, 2, 3), "hex8", origin=-size / 2)
    c = m.nodes[m.cells["hex8"]].mean(1)
    sets = {"tongue": {"hex8": np.flatnonzero(c[:, 0] < 0.01)}, "hyoid": {"hex8": np.flatnonzero(c[:, 0] > 0.01)}}
    return Mesh(m.nodes, m.cells, m.node_sets, sets)


def palate():
    """A horizontal strip above the box, spanning y in [-0.01, 0.01]: its cut is an open line."""
    v = np.array([[-0.02, -0.01, 0.02], [0.02, -0.01, 0.02], [0.02, 0.01, 0.02], [-0.02, 0.01, 0.02]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def png_ok(path):
    with open(path, "rb") as fh:
        return fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_no_pyplot_import_and_styles(tmp_path):
    assert style_for("initial")["linestyle"] == "-"
    assert style_for("final upright")["linestyle"] == ":"
    assert style_for("Supine, 1 s")["linestyle"] == "--"
    assert style_for("t = 0.5 s", 1)["linestyle"] == ":"
    m = tongue_like()
    fig = plot_contours(m, [("initial", m.nodes), ("upright", m.nodes * 0.9)], path=tmp_path / "c.png")
    assert png_ok(tmp_path / "c.png")
    assert fig.axes


def test_contours_geometry_and_frame(tmp_path):
    m = tongue_like()
    x = m.nodes + np.array([0.003, 0.0, -0.002])
    fig = plot_contours(m, [("initial", m.nodes), ("supine", x)], surfaces={"hard_palate": palate()})
    ax = fig.axes[0]
    lines = ax.get_lines()
    grey = [ln for ln in lines if ln.get_color() == plotting.HARD_STRUCTURE_STYLE["color"]]
    assert len(grey) == 1
    assert np.allclose(grey[0].get_ydata(), 0.02) and sorted(grey[0].get_xdata()[[0, -1]]) == pytest.approx([-0.02, 0.02])
    solid = [ln for ln in lines if ln.get_label() == "initial"][0]
    dashed = [ln for ln in lines if ln.get_label() == "supine"][0]
    assert solid.get_linestyle() == "-" and dashed.get_linestyle() == "--"
    # only the 'tongue' cell set (x < 0.01) is drawn: x spans [-0.02, 0.01]
    xs = solid.get_xdata()
    assert xs.min() == pytest.approx(-0.02) and xs.max() == pytest.approx(0.01)
    assert dashed.get_xdata().max() == pytest.approx(0.013) and dashed.get_ydata().min() == pytest.approx(-0.017)
    # +x (posterior) to the right, equal aspect
    assert not ax.xaxis_inverted() and ax.get_aspect() == 1.0
    # whole mesh when asked
    fig2 = plot_contours(m, [("initial", m.nodes)], cell_set=None)
    assert fig2.axes[0].get_lines()[0].get_xdata().max() == pytest.approx(0.02)


def test_midsagittal_contours_low_level_forms():
    from matplotlib.figure import Figure

    m = tongue_like()
    c = contours_2d(m, m.nodes, cell_set="tongue")
    assert len(c) == 1 and c[0].shape[1] == 2
    hard = surface_contours_2d({"palate": palate(), "missed": (palate()[0] + [0, 1.0, 0], palate()[1])})
    assert len(hard["palate"]) == 1 and hard["missed"] == []
    ax = Figure().add_subplot(1, 1, 1)
    midsagittal_contours(ax, {"initial": c, "upright": [c[0] * 0.9]}, hard, styles={"upright": {"color": "r"}})
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert "initial" in labels and "upright" in labels and "hard structures" in labels
    ax2 = Figure().add_subplot(1, 1, 1)
    midsagittal_contours(ax2, [("a", c), ("b", c[0], {"linestyle": "-."})])
    assert ax2.get_lines()[1].get_linestyle() == "-."


def test_plot_history(tmp_path):
    t = np.linspace(0, 1, 11)
    fig = plot_history(t, {"GGP": t, "MH": 2 * t, "both": np.stack([t, t], 1)}, "muscle force [N]",
                       path=tmp_path / "f.png", title="forces")
    assert png_ok(tmp_path / "f.png")
    assert len(fig.axes[0].get_lines()) == 4


def write_run(d, m, muscles=True, n=5, nan_last=False, surfaces=None, scene_name="fig5_upright", drop=-0.001):
    names = ["GGP_L", "MH"] if muscles else []
    with OutputWriter(d, m, every=0.01, scene={"scene": {"name": scene_name}}, muscle_names=names,
                      surfaces=surfaces) as w:
        for i in range(n):
            t = 0.01 * i
            x = m.nodes + np.array([0.0, 0.0, drop * i])
            if nan_last and i == n - 1:
                x[0] = np.nan
            s = {"energy_kinetic": 0.1 * i, "energy_strain": 0.2 * i}
            if muscles:
                s["muscle_force"] = [0.5 * i, 0.0]
            w.write_frame(t, x, s)
        w.finalize("ok" if not nan_last else "unstable", "")


def test_plot_result(tmp_path):
    m = tongue_like()
    write_run(tmp_path / "a", m, surfaces={"hard_palate": palate()})
    paths = plot_result(tmp_path / "a")
    names = sorted(p.split("/")[-1] for p in paths)
    assert names == ["contour.png", "energy.png", "forces.png"]
    assert all(png_ok(p) for p in paths)
    # passive run: no forces.png; an unstable run's NaN last frame is skipped
    write_run(tmp_path / "b", m, muscles=False, nan_last=True)
    paths = plot_result(tmp_path / "b")
    assert sorted(p.split("/")[-1] for p in paths) == ["contour.png", "energy.png"]


def test_plot_result_of_crashed_run(tmp_path):
    m = tongue_like()
    with pytest.raises(RuntimeError):
        with OutputWriter(tmp_path, m, every=0.01) as w:
            w.write_frame(0.0, m.nodes, {"energy_kinetic": 0.0})
            raise RuntimeError("crash")
    paths = plot_result(tmp_path)
    assert any(p.endswith("contour.png") for p in paths)


def test_plot_comparison(tmp_path):
    m = tongue_like()
    write_run(tmp_path / "up", m, scene_name="fig3_upright", surfaces={"hard_palate": palate()})
    write_run(tmp_path / "sup", m, scene_name="fig3_supine", drop=-0.002)
    fig = plot_comparison([tmp_path / "up", tmp_path / "sup"], path=tmp_path / "fig3.png")
    assert png_ok(tmp_path / "fig3.png")
    styles = {ln.get_label().split(" (")[0]: ln.get_linestyle() for ln in fig.axes[0].get_lines()}
    assert styles["initial"] == "-" and styles["fig3_upright"] == ":" and styles["fig3_supine"] == "--"
    fig = plot_comparison({"upright": tmp_path / "up", "supine": tmp_path / "sup"})
    assert len(fig.axes[0].get_lines()) == 4  # initial, two finals, palate


def test_library_does_not_use_pyplot_state(tmp_path):
    m = tongue_like()
    had = "matplotlib.pyplot" in sys.modules
    if not had:
        plot_contours(m, [("initial", m.nodes)])
        plot_history([0, 1], {"a": [0, 1]}, "a")
        assert "matplotlib.pyplot" not in sys.modules


def test_head_in_parentheses_sets_the_paper_line_style():
    from tongue_fem.plotting import style_for

    assert style_for("fig5_upright (supine)")["linestyle"] == style_for("supine")["linestyle"]
    assert style_for("fig5_supine (upright)")["linestyle"] == style_for("upright")["linestyle"]
    assert style_for("supine")["linestyle"] != style_for("upright")["linestyle"]
