"""plotting: the figure data equals the trace, the figures draw that data, files are written; Fig. 2
for the paper's two-link run, the joints figure for any N (a synthetic 7-joint trace)."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

from constrained_smc_ros.analysis import plot_run, plotting
from constrained_smc_ros.analysis.trace import FIELDS, Trace
from constrained_smc_ros.models.presets import preset_urdf_path
from constrained_smc_ros.models.two_link_equations import TwoLinkParams, forward_kinematics
from sim_node.loops.paper import ScenarioConfig, run_scenario
from trace_util import synthetic_trace

RAD2DEG = 180.0 / math.pi


@pytest.fixture(scope="module")
def trace() -> Trace:
    metrics, tr = run_scenario(ScenarioConfig(record=True))
    assert tr is not None and metrics["reached"] == ["B", "C"]
    return tr


@pytest.fixture(scope="module")
def short_trace(trace: Trace) -> Trace:
    """The paper run at every 20th sample (about 500, its events kept): the file tests check the
    writing of each format, which a figure of the full 10,000 samples only makes slower."""
    short = dataclasses.replace(trace, **{name: getattr(trace, name)[::20] for name in FIELDS})
    assert short.is_paper_two_link and 400 < len(short) < len(trace) / 10
    return short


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


MAGIC = {".png": b"\x89PNG", ".svg": b"<?xml", ".pdf": b"%PDF"}


@pytest.fixture(scope="module")
def written(short_trace: Trace, tmp_path_factory):
    """Fig. 2 and the modes figure, each written once in each format into a folder not yet there:
    {(name, ext): (what the function returned, the path)}, and pyplot's figures after all six
    (None: pyplot never imported)."""
    folder = tmp_path_factory.mktemp("figures") / "sub"
    out = {}
    for ext in MAGIC:
        for fn, name in ((plotting.plot_fig2, "fig2"), (plotting.plot_modes, "modes")):
            path = folder / f"{name}{ext}"
            out[name, ext] = (fn(short_trace, path), path)
    plt = sys.modules.get("matplotlib.pyplot")
    return out, None if plt is None else plt.get_fignums()


@pytest.mark.parametrize("ext", list(MAGIC))
def test_files_by_extension(written, ext: str) -> None:
    files, _ = written
    for name in ("fig2", "modes"):
        returned, path = files[name, ext]
        assert returned == str(path)
        data = path.read_bytes()
        assert len(data) > 10_000 and data.startswith(MAGIC[ext])


def test_bad_extension_and_empty_trace(short_trace: Trace, tmp_path) -> None:
    with pytest.raises(ValueError, match="format"):
        plotting.plot_fig2(short_trace, tmp_path / "fig.jpg2")
    assert not (tmp_path / "fig.jpg2").exists()
    with pytest.raises(ValueError, match="no samples"):
        plotting.fig2_data(Trace.empty(["A"], [(0.9, 0.1)]))


def test_no_pyplot_global_state(written) -> None:
    _, fignums = written  # plot_fig2 and plot_modes draw without pyplot's figure manager
    assert fignums is None or fignums == []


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


# ---------------------------------------------------------------- N joints

PANDA_URDF = preset_urdf_path("panda")
URDF = """<robot name="r">
  <link name="l0"/><link name="l1"/><link name="l2"/>
  <joint name="panda_joint1" type="revolute"><parent link="l0"/><child link="l1"/>
    <limit lower="-1" upper="1" velocity="2.175" effort="87"/></joint>
  <joint name="panda_joint7" type="revolute"><parent link="l1"/><child link="l2"/>
    <limit lower="-1" upper="1" velocity="2.61" effort="12"/></joint>
  <joint name="fixed" type="fixed"><parent link="l1"/><child link="l2"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def trace7() -> Trace:
    return synthetic_trace()


def test_joints_data_is_the_trace_in_rad_s(trace7: Trace) -> None:
    limits = {"panda_joint1": 2.175, "panda_joint7": 2.61, "panda_finger_joint1": 0.2}
    d = plotting.joints_data(trace7, limits)
    np.testing.assert_array_equal(d["t_s"], trace7.t)
    for j in range(1, 8):
        for key in ("q_dot", "l_upper", "l_lower", "eta_upper", "eta_lower"):
            np.testing.assert_array_equal(d[f"{key}{j}_rad_s"], col(getattr(trace7, key), j - 1), err_msg=key)
    assert float(d["limit1_rad_s"]) == 2.175 and float(d["limit7_rad_s"]) == 2.61
    assert not any(f"limit{j}_rad_s" in d for j in range(2, 7))  # joints the mapping does not name
    np.testing.assert_array_equal(d["event_t_s"], [trace7.t_waypoints["B"], trace7.t_waypoints["C"], trace7.t_payload])
    # limits as a sequence in joint order; None / 0 = none
    d = plotting.joints_data(trace7, [1.0, None, 0.0, 2.0, 2.0, 2.0, 2.0])
    assert float(d["limit1_rad_s"]) == 1.0 and "limit2_rad_s" not in d and "limit3_rad_s" not in d
    with pytest.raises(ValueError, match="7 joints"):
        plotting.joints_data(trace7, [1.0, 2.0])


def test_joints_figure_draws_its_data(trace7: Trace) -> None:
    limits = [2.175] * 4 + [2.61] * 3
    d = plotting.joints_data(trace7, limits)
    fig = plotting.make_joints(trace7, limits, title="panda")
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 7
    t = d["t_s"]
    for j in range(1, 8):
        title = f"joint {j} (panda_joint{j}): velocity"
        vel = lines_of(fig, title)
        for y in (d[f"q_dot{j}_rad_s"], d[f"l_upper{j}_rad_s"], -d[f"l_lower{j}_rad_s"],
                  d[f"eta_upper{j}_rad_s"], -d[f"eta_lower{j}_rad_s"]):
            assert contains_line(vel, t, y)
        ax = next(a for a in visible if a.get_title() == title)
        assert "(rad/s)" in ax.get_ylabel()
        short = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2]
        # the limit: two dashed black horizontal lines at +-limit over the whole run
        lim = [ln for ln in short if ln.get_linestyle() == "--"]
        assert sorted(float(ln.get_ydata()[0]) for ln in lim) == pytest.approx([-limits[j - 1], limits[j - 1]])
        assert all(list(ln.get_xdata()) == [t[0], t[-1]] and ln.get_color() == "k" for ln in lim)
        # the waypoint arrivals and the payload: vertical lines
        vlines = {float(ln.get_xdata()[0]) for ln in short if ln.get_xdata()[0] == ln.get_xdata()[1]}
        assert set(d["event_t_s"]) <= vlines
        styles = {ln.get_linestyle() for ln in ax.get_lines() if len(ln.get_xdata()) == len(t)}
        assert "--" in styles  # funnel and manifolds dashed
    assert sum(ax.get_xlabel() == "t (s)" for ax in visible) == 2  # the lowest panel of each column


def test_joints_figure_without_limits_and_for_few_joints() -> None:
    tr = synthetic_trace(joints=["a", "b", "c"])
    fig = plotting.make_joints(tr)
    assert [ax.get_title() for ax in fig.axes] == [f"joint {j} ({n}): velocity"
                                                   for j, n in ((1, "a"), (2, "b"), (3, "c"))]
    assert all(len(ln.get_xdata()) != 2 or ln.get_xdata()[0] == ln.get_xdata()[1]
               for ax in fig.axes for ln in ax.get_lines())  # only event lines are short: no limit drawn


def test_modes_for_seven_joints(trace7: Trace) -> None:
    d = plotting.modes_data(trace7)
    fig = plotting.make_modes(trace7)
    for j in range(1, 8):
        np.testing.assert_array_equal(d[f"mode{j}"], [m[j - 1] for m in trace7.mode])
        label = f"joint {j} (panda_joint{j})"
        assert contains_line(lines_of(fig, f"{label}: active mode"), d["t_s"], d[f"mode{j}"].astype(float))
        for key in ("sigma_r", "sigma_c1", "sigma_c2"):
            assert contains_line(lines_of(fig, f"{label}: sliding variables"), d["t_s"], d[f"{key}{j}_rad_s"])
    assert sum(ax.get_visible() for ax in fig.axes) == 14


def test_fig2_refuses_an_arm_trace(trace7: Trace) -> None:
    with pytest.raises(ValueError, match="two-link"):
        plotting.fig2_data(trace7)


def test_velocity_limits_from_urdf(tmp_path) -> None:
    assert plotting.velocity_limits_from_urdf(URDF) == {"panda_joint1": 2.175, "panda_joint7": 2.61}
    path = tmp_path / "r.urdf"
    path.write_text(URDF)
    assert plotting.velocity_limits_from_urdf(str(path)) == {"panda_joint1": 2.175, "panda_joint7": 2.61}
    with pytest.raises(ValueError, match="not a URDF"):
        plotting.velocity_limits_from_urdf("<robot>")
    limits = plotting.velocity_limits_from_urdf(str(PANDA_URDF))
    assert limits == {**{f"panda_joint{j}": 2.175 for j in range(1, 5)},
                      **{f"panda_joint{j}": 2.61 for j in range(5, 8)},
                      "panda_finger_joint1": 0.2, "panda_finger_joint2": 0.2}


def test_plot_run_picks_the_joints_figure_for_an_arm_bag(tmp_path, capsys) -> None:
    from constrained_smc_ros.analysis.bag_writer import write_trace_bag

    trace7 = synthetic_trace(dt_s=0.01)  # 300 samples: the drawing, not the data, is under test
    bag = tmp_path / "panda_bag"
    write_trace_bag(trace7, bag, extra_joints=["panda_finger_joint1", "panda_finger_joint2"])
    urdf = tmp_path / "r.urdf"
    urdf.write_text(URDF)
    out, modes = tmp_path / "joints.png", tmp_path / "modes.png"
    assert plot_run.main([str(bag), "--out", str(out), "--modes", str(modes), "--urdf", str(urdf)]) == 0
    text = capsys.readouterr().out
    assert "joints figure (7 joints, 2 velocity limits)" in text and "WP-B" in text
    assert out.read_bytes().startswith(b"\x89PNG") and out.stat().st_size > 10_000 and modes.stat().st_size > 10_000
    # the URDF recorded in the bag (robot_description) serves when --urdf is not given
    bag2 = tmp_path / "panda_bag_urdf"
    write_trace_bag(trace7, bag2, robot_description=URDF)
    assert plot_run.main([str(bag2), "--out", str(tmp_path / "j2.svg")]) == 0
    assert "joints figure (7 joints, 2 velocity limits)" in capsys.readouterr().out
    assert plot_run.velocity_limits(plot_run.build_parser().parse_args([str(bag)])) is None  # neither
    assert plot_run.main([str(bag), "--out", str(tmp_path / "j4.png"), "--urdf", str(tmp_path / "none.urdf")]) == 2
