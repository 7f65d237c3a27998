"""plotting: the figure data equals the trace, the figures draw that data, files are written."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from constrained_smc_ros import plot_run, plotting
from constrained_smc_ros.trace import Trace
from constrained_smc_ros.two_link import TwoLinkParams, forward_kinematics
from sim_node.offline import ScenarioConfig, run_scenario

RAD2DEG = 180.0 / math.pi


@pytest.fixture(scope="module")
def trace() -> Trace:
    metrics, tr = run_scenario(ScenarioConfig(record=True))
    assert tr is not None and metrics["reached"] == ["B", "C"]
    return tr


def col(values, j: int) -> np.ndarray:
    return np.asarray(values, dtype=float)[:, j]


def test_fig2_data_is_the_trace_in_plot_units(trace: Trace) -> None:
    d = plotting.fig2_data(trace)
    np.testing.assert_array_equal(d["t_s"], trace.t)
    np.testing.assert_array_equal(d["ee_x_m"], col(trace.ee, 0))
    np.testing.assert_array_equal(d["ee_y_m"], col(trace.ee, 1))
    np.testing.assert_array_equal(d["waypoint_x_m"], [p[0] for p in trace.waypoint_xy])
    for j in (1, 2):
        for key, src, scale in (("q{}_deg", trace.q, RAD2DEG), ("w{}_deg", trace.w, RAD2DEG),
                                ("q_dot{}_deg_s", trace.q_dot, RAD2DEG),
                                ("l_upper{}_deg_s", trace.l_upper, RAD2DEG),
                                ("l_lower{}_deg_s", trace.l_lower, RAD2DEG),
                                ("eta_upper{}_deg_s", trace.eta_upper, RAD2DEG),
                                ("eta_lower{}_deg_s", trace.eta_lower, RAD2DEG),
                                ("tau{}_nm", trace.tau, 1.0)):
            np.testing.assert_allclose(d[key.format(j)], col(src, j - 1) * scale, rtol=1e-15, err_msg=key)
    # waypoint instants, then the payload (picked up at WP-B)
    np.testing.assert_array_equal(d["event_t_s"], [trace.t_waypoints["B"], trace.t_waypoints["C"], trace.t_payload])


def test_fig2_data_shows_the_paper_result(trace: Trace) -> None:
    """Fig. 2's claims, read from the figure data: bounds hold, manifolds inside bounds, WPs reached."""
    d = plotting.fig2_data(trace)
    for j in (1, 2):
        v = d[f"q_dot{j}_deg_s"]
        assert np.all(v < d[f"l_upper{j}_deg_s"]) and np.all(v > -d[f"l_lower{j}_deg_s"])
        assert np.all(d[f"eta_upper{j}_deg_s"] < d[f"l_upper{j}_deg_s"])
    for name, (x, y) in zip(trace.waypoint_names, trace.waypoint_xy):
        arm = d[f"arm_{name}_xy_m"]
        assert arm.shape == (3, 2)
        np.testing.assert_array_equal(arm[0], [0.0, 0.0])
        p = TwoLinkParams()
        assert math.hypot(*(arm[1])) == pytest.approx(p.d1)
        assert math.hypot(*(arm[2] - arm[1])) == pytest.approx(p.d2)
        assert math.hypot(arm[2, 0] - x, arm[2, 1] - y) < 0.005 + 1e-3  # reached within the switch distance


def test_arm_configuration_is_the_measured_pose_at_the_instant(trace: Trace) -> None:
    arms = plotting.arm_configurations(trace)
    assert list(arms) == ["A", "B", "C"]
    np.testing.assert_allclose(arms["A"][2], forward_kinematics(*trace.q[0], TwoLinkParams()), atol=1e-12)
    k = int(np.searchsorted(trace.t, trace.t_waypoints["B"]))
    np.testing.assert_allclose(arms["B"][2], trace.ee[k], atol=1e-12)


def lines_of(fig, title_part: str):
    out = [(x, y) for title, x, y in plotting.plotted_lines(fig) if title_part in title and len(x) > 2]
    assert out, f"no lines in an axes titled like {title_part!r}"
    return out


def contains_line(lines, x, y) -> bool:
    return any(len(lx) == len(x) and np.array_equal(lx, x) and np.allclose(ly, y, equal_nan=True)
               for lx, ly in lines)


def test_fig2_draws_its_data(trace: Trace) -> None:
    d = plotting.fig2_data(trace)
    fig = plotting.make_fig2(trace)
    t = d["t_s"]
    assert contains_line(lines_of(fig, "(a)"), d["ee_x_m"], d["ee_y_m"])
    for j, panel in ((1, "(b)"), (2, "(c)")):
        angle = lines_of(fig, f"{panel} joint {j}: angle")
        assert contains_line(angle, t, d[f"q{j}_deg"]) and contains_line(angle, t, d[f"w{j}_deg"])
        vel = lines_of(fig, f"{panel} joint {j}: angular velocity")
        for y in (d[f"q_dot{j}_deg_s"], d[f"l_upper{j}_deg_s"], -d[f"l_lower{j}_deg_s"],
                  d[f"eta_upper{j}_deg_s"], -d[f"eta_lower{j}_deg_s"]):
            assert contains_line(vel, t, y)
    torques = lines_of(fig, "(d)")
    assert contains_line(torques, t, d["tau1_nm"]) and contains_line(torques, t, d["tau2_nm"])
    # bounds and manifolds dashed; events marked as vertical lines on every time axis
    for ax in fig.axes:
        if "velocity" in ax.get_title():
            styles = {ln.get_linestyle() for ln in ax.get_lines() if len(ln.get_xdata()) == len(t)}
            assert "--" in styles
        if ax.get_xlabel() == "t (s)":
            vlines = {float(np.asarray(ln.get_xdata())[0]) for ln in ax.get_lines() if len(ln.get_xdata()) == 2}
            assert set(d["event_t_s"]) <= vlines


def test_axis_labels_carry_units(trace: Trace) -> None:
    fig = plotting.make_fig2(trace)
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert "y (m)" in ylabels and "torque (N m)" in ylabels
    assert sum("(deg)" in s for s in ylabels) == 2 and sum("(deg/s)" in s for s in ylabels) == 2
    assert all(ax.get_xlabel() in ("x (m)", "t (s)") for ax in fig.axes)
    fig = plotting.make_modes(trace)
    assert sum("(rad/s)" in ax.get_ylabel() for ax in fig.axes) == 2


def test_modes_data_and_drawing(trace: Trace) -> None:
    d = plotting.modes_data(trace)
    for j in (1, 2):
        np.testing.assert_array_equal(d[f"mode{j}"], [m[j - 1] for m in trace.mode])
        for key in ("sigma_r", "sigma_c1", "sigma_c2"):
            np.testing.assert_array_equal(d[f"{key}{j}_rad_s"], col(getattr(trace, key), j - 1))
    # the paper run uses all three modes on joint 1 (tracking, upper bound, lower bound after B)
    assert set(np.unique(d["mode1"])) == {0, 1, 2}
    fig = plotting.make_modes(trace)
    for j in (1, 2):
        assert contains_line(lines_of(fig, f"joint {j}: active mode"), d["t_s"], d[f"mode{j}"].astype(float))
        sl = lines_of(fig, f"joint {j}: sliding variables")
        for key in ("sigma_r", "sigma_c1", "sigma_c2"):
            assert contains_line(sl, d["t_s"], d[f"{key}{j}_rad_s"])


@pytest.mark.parametrize("ext,magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"), (".pdf", b"%PDF")])
def test_files_by_extension(trace: Trace, tmp_path, ext: str, magic: bytes) -> None:
    for fn, name in ((plotting.plot_fig2, "fig2"), (plotting.plot_modes, "modes")):
        path = tmp_path / "sub" / f"{name}{ext}"
        assert fn(trace, path) == str(path)
        data = path.read_bytes()
        assert len(data) > 10_000 and data.startswith(magic)


def test_bad_extension_and_empty_trace(trace: Trace, tmp_path) -> None:
    with pytest.raises(ValueError, match="format"):
        plotting.plot_fig2(trace, tmp_path / "fig.jpg2")
    assert not (tmp_path / "fig.jpg2").exists()
    with pytest.raises(ValueError, match="no samples"):
        plotting.fig2_data(Trace.empty(["A"], [(0.9, 0.1)]))


def test_no_pyplot_global_state(trace: Trace, tmp_path) -> None:
    plotting.plot_fig2(trace, tmp_path / "f.png")
    plotting.plot_modes(trace, tmp_path / "m.png")
    plt = sys.modules.get("matplotlib.pyplot")
    assert plt is None or plt.get_fignums() == []


def test_plot_run_offline(tmp_path, capsys) -> None:
    fig, modes, bag = tmp_path / "fig2.png", tmp_path / "modes.svg", tmp_path / "offline_bag"
    assert plot_run.main(["--offline", "--out", str(fig), "--modes", str(modes), "--save-bag", str(bag)]) == 0
    assert fig.stat().st_size > 10_000 and modes.stat().st_size > 10_000
    assert "WP-B" in capsys.readouterr().out
    # the saved bag plots through the bag path of the same command
    fig_b = tmp_path / "from_bag.pdf"
    assert plot_run.main([str(bag), "--out", str(fig_b)]) == 0
    assert fig_b.read_bytes().startswith(b"%PDF")


def test_plot_run_arguments(tmp_path) -> None:
    with pytest.raises(SystemExit) as exc:
        plot_run.main(["--out", str(tmp_path / "f.png")])  # neither BAG nor --offline
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        plot_run.main(["--offline", "--out", str(tmp_path / "f.bmp")])
    assert plot_run.main([str(tmp_path / "missing_bag"), "--out", str(tmp_path / "f.png")]) == 2
