"""Figures of a run: the paper's Fig. 2, the N-joint velocity figure, and the sliding-variable /
mode figure.

Every figure is drawn from a :class:`~constrained_smc_ros.analysis.trace.Trace` (offline run or a bag read
back by :mod:`constrained_smc_ros.analysis.bag_reader`).  Fig. 2 (:func:`make_fig2`) is the paper's two-link
trace only (Cartesian path, angles, velocities, torques); the joints figure (:func:`make_joints`)
takes any N: one panel per joint, its velocity inside the funnel +-l_j, the manifolds +-eta_j,
the joint's velocity limit (the URDF's ``<limit velocity>``, :func:`velocity_limits_from_urdf`)
and the waypoint arrivals; the mode figure (:func:`make_modes`) takes any N too.  Each figure has
a pure data function (:func:`fig2_data`, :func:`joints_data`, :func:`modes_data`) returning every
array a panel draws, in the units of the axis labels; the plot functions draw exactly those
arrays, so tests compare figure data with the trace without reading pixels.

Matplotlib is used through the object API with the Agg canvas (no ``pyplot``, no global state);
the output format follows the file extension (``.png``, ``.svg``, ``.pdf``).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from constrained_smc_ros.analysis.trace import Trace
from constrained_smc_ros.models.two_link_equations import TwoLinkParams

RAD2DEG = 180.0 / math.pi

#: file extensions :func:`save_figure` accepts, mapped to the matplotlib format name
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}

#: mode values of ``controller_state`` / :class:`Trace` and their labels
MODE_LABELS = {0: "tracking", 1: "upper c1", 2: "lower c2"}

PathLike = Union[str, "os.PathLike[str]"]

_EVENT_STYLE = {"color": "0.45", "linestyle": ":", "linewidth": 1.0}
_PAYLOAD_STYLE = {"color": "tab:red", "linestyle": "-.", "linewidth": 1.0}


def _rows(values: Sequence[Sequence[float]], n: int, k: int = 2) -> np.ndarray:
    """A list of per-joint tuples as an ``(n, k)`` float array (empty lists give zero rows)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return np.zeros((n, k))
    return a.reshape(n, k)


def _check(trace: Trace) -> int:
    n = len(trace.t)
    if n == 0:
        raise ValueError("the trace has no samples")
    return n


def _check_paper(trace: Trace) -> int:
    n = _check(trace)
    if not trace.is_paper_two_link:
        raise ValueError(f"Fig. 2 is drawn from the paper's two-link trace (2 joints, Cartesian waypoints); "
                         f"this trace has {trace.n_joints} joints: use make_joints")
    return n


def event_times(trace: Trace) -> Dict[str, float]:
    """Instants to mark on the time axes (s): ``{"WP-B": 5.05, ..., "payload": 5.05}``."""
    out = {f"WP-{name}": float(t) for name, t in sorted(trace.t_waypoints.items(), key=lambda kv: kv[1])}
    if trace.t_payload is not None:
        out["payload"] = float(trace.t_payload)
    return out


def arm_configurations(trace: Trace, model: TwoLinkParams = TwoLinkParams()) -> Dict[str, np.ndarray]:
    """Arm drawn at each waypoint: ``{name: 3x2 array of (x, y) m}`` for base, elbow, end effector.

    The configuration is the measured joint angle at the instant the waypoint was reached
    (the first waypoint: the first sample).  Unreached waypoints are left out.
    """
    t = np.asarray(trace.t, dtype=float)
    q = _rows(trace.q, len(t))
    instants: Dict[str, float] = {}
    if trace.waypoint_names:
        instants[trace.waypoint_names[0]] = float(t[0])
    for name in trace.waypoint_names[1:]:
        if name in trace.t_waypoints:
            instants[name] = float(trace.t_waypoints[name])
    arms: Dict[str, np.ndarray] = {}
    for name, tw in instants.items():
        k = int(np.clip(np.searchsorted(t, tw, side="left"), 0, len(t) - 1))
        q1, q2 = q[k]
        elbow = (model.d1 * math.cos(q1), model.d1 * math.sin(q1))
        tip = (elbow[0] + model.d2 * math.cos(q1 + q2), elbow[1] + model.d2 * math.sin(q1 + q2))
        arms[name] = np.array([(0.0, 0.0), elbow, tip])
    return arms


def fig2_data(trace: Trace, model: TwoLinkParams = TwoLinkParams()) -> Dict[str, np.ndarray]:
    """Every array Fig. 2 draws, keyed by name with the unit as suffix.

    Keys: ``t_s``; panel (a): ``ee_x_m``, ``ee_y_m``, ``waypoint_x_m``, ``waypoint_y_m``,
    ``arm_<name>_xy_m`` (3x2: base, elbow, tip); panels (b)/(c) for joint ``j`` in 1, 2:
    ``q<j>_deg``, ``w<j>_deg``, ``q_dot<j>_deg_s``, ``l_upper<j>_deg_s``, ``l_lower<j>_deg_s``
    (drawn at ``-l_lower``), ``eta_upper<j>_deg_s``, ``eta_lower<j>_deg_s`` (drawn at ``-eta_lower``);
    panel (d): ``tau<j>_nm``; events: ``event_t_s`` (waypoint instants, then the payload).
    Bounds and manifolds are positive magnitudes: the velocity must stay in ``[-l_lower, l_upper]``.
    """
    n = _check_paper(trace)
    d: Dict[str, np.ndarray] = {"t_s": np.asarray(trace.t, dtype=float)}
    ee = _rows(trace.ee, n)
    d["ee_x_m"], d["ee_y_m"] = ee[:, 0].copy(), ee[:, 1].copy()
    wp = np.asarray(trace.waypoint_xy, dtype=float).reshape(-1, 2)
    d["waypoint_x_m"], d["waypoint_y_m"] = wp[:, 0].copy(), wp[:, 1].copy()
    for name, xy in arm_configurations(trace, model).items():
        d[f"arm_{name}_xy_m"] = xy
    per_joint = {
        "q": ("_deg", trace.q, RAD2DEG), "w": ("_deg", trace.w, RAD2DEG),
        "q_dot": ("_deg_s", trace.q_dot, RAD2DEG),
        "l_upper": ("_deg_s", trace.l_upper, RAD2DEG), "l_lower": ("_deg_s", trace.l_lower, RAD2DEG),
        "eta_upper": ("_deg_s", trace.eta_upper, RAD2DEG), "eta_lower": ("_deg_s", trace.eta_lower, RAD2DEG),
        "tau": ("_nm", trace.tau, 1.0),
    }
    for key, (unit, values, scale) in per_joint.items():
        a = _rows(values, n) * scale
        for j in range(2):
            d[f"{key}{j + 1}{unit}"] = a[:, j].copy()
    d["event_t_s"] = np.array(list(event_times(trace).values()), dtype=float)
    return d


def modes_data(trace: Trace) -> Dict[str, np.ndarray]:
    """Every array the mode figure draws, for joint ``j`` in 1..N: ``t_s``, ``sigma_r<j>_rad_s``,
    ``sigma_c1<j>_rad_s``, ``sigma_c2<j>_rad_s``, ``mode<j>`` (0 tracking, 1 upper c1, 2 lower c2,
    -1 unknown), ``event_t_s``."""
    n = _check(trace)
    k = trace.n_joints
    d: Dict[str, np.ndarray] = {"t_s": np.asarray(trace.t, dtype=float)}
    for key in ("sigma_r", "sigma_c1", "sigma_c2"):
        a = _rows(getattr(trace, key), n, k)
        for j in range(k):
            d[f"{key}{j + 1}_rad_s"] = a[:, j].copy()
    m = np.asarray(trace.mode, dtype=int).reshape(n, k)
    for j in range(k):
        d[f"mode{j + 1}"] = m[:, j].copy()
    d["event_t_s"] = np.array(list(event_times(trace).values()), dtype=float)
    return d


def velocity_limits_from_urdf(urdf: str) -> Dict[str, float]:
    """``{joint: <limit velocity>}`` (rad/s, or m/s for a prismatic joint) of every joint of a
    URDF that states one; ``urdf`` is the XML text or a file path."""
    text = urdf
    if not urdf.lstrip().startswith("<"):
        with open(urdf, encoding="utf-8") as f:
            text = f.read()
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"not a URDF: {exc}") from None
    out: Dict[str, float] = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is None or joint.get("name") is None or limit.get("velocity") is None:
            continue
        try:
            v = float(limit.get("velocity"))
        except ValueError:
            continue
        if math.isfinite(v) and v > 0.0:
            out[joint.get("name")] = v
    return out


VelocityLimits = Union[Mapping[str, float], Sequence[Optional[float]], None]


def _limits(trace: Trace, velocity_limits: VelocityLimits) -> List[Optional[float]]:
    """Per joint of ``trace``: its velocity limit or None; a mapping is looked up by joint name,
    a sequence is in joint order (None, 0 or inf: no limit)."""
    k = trace.n_joints
    if velocity_limits is None:
        return [None] * k
    if isinstance(velocity_limits, Mapping):
        if not trace.joint_names:
            raise ValueError("velocity limits by joint name need a trace with joint_names")
        values = [velocity_limits.get(name) for name in trace.joint_names]
    else:
        values = list(velocity_limits)
        if len(values) != k:
            raise ValueError(f"velocity_limits has {len(values)} values for {k} joints")
    return [float(v) if v is not None and math.isfinite(float(v)) and float(v) > 0.0 else None for v in values]


def joints_data(trace: Trace, velocity_limits: VelocityLimits = None) -> Dict[str, np.ndarray]:
    """Every array the joints figure draws, for joint ``j`` in 1..N (rad/s, the URDF's unit):
    ``t_s``; ``q_dot<j>_rad_s``; ``l_upper<j>_rad_s``, ``l_lower<j>_rad_s`` (the funnel, drawn at
    ``+l_upper`` and ``-l_lower``); ``eta_upper<j>_rad_s``, ``eta_lower<j>_rad_s`` (the manifolds,
    drawn likewise); ``limit<j>_rad_s`` (the velocity limit, a scalar, drawn at +-limit; only for
    joints that have one); ``event_t_s`` (waypoint arrivals, then the payload).

    ``velocity_limits``: ``{joint name: rad/s}`` (e.g. :func:`velocity_limits_from_urdf`; joints
    it does not name have none) or one value per joint in trace order (None: none).
    """
    n = _check(trace)
    k = trace.n_joints
    limits = _limits(trace, velocity_limits)
    d: Dict[str, np.ndarray] = {"t_s": np.asarray(trace.t, dtype=float)}
    for key in ("q_dot", "l_upper", "l_lower", "eta_upper", "eta_lower"):
        a = _rows(getattr(trace, key), n, k)
        for j in range(k):
            d[f"{key}{j + 1}_rad_s"] = a[:, j].copy()
    for j, lim in enumerate(limits):
        if lim is not None:
            d[f"limit{j + 1}_rad_s"] = np.array(lim)
    d["event_t_s"] = np.array(list(event_times(trace).values()), dtype=float)
    return d


def _mark_events(ax, trace: Trace, label: bool = False) -> None:
    for name, t in event_times(trace).items():
        style = _PAYLOAD_STYLE if name == "payload" else _EVENT_STYLE
        ax.axvline(t, **style, label=(name if label else None))


def save_figure(fig: Figure, path: PathLike) -> str:
    """Write ``fig`` in the format of the extension of ``path`` (png, svg, pdf); return the path."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise ValueError(f"unsupported figure format {ext!r} for {path!r}; use one of {sorted(FORMATS)}")
    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    FigureCanvasAgg(fig)  # attach an Agg canvas: no pyplot, no global figure manager
    fig.savefig(path, format=FORMATS[ext], dpi=150)
    return path


def make_fig2(trace: Trace, model: TwoLinkParams = TwoLinkParams(), title: Optional[str] = None) -> Figure:
    """Build the Fig. 2 figure from :func:`fig2_data` (not saved)."""
    d = fig2_data(trace, model)
    t = d["t_s"]
    fig = Figure(figsize=(13.0, 11.0), layout="constrained")
    gs = fig.add_gridspec(3, 2)
    if title:
        fig.suptitle(title)

    # (a) end-effector path, waypoints, arm configurations
    ax = fig.add_subplot(gs[0, 0])
    ax.plot(d["ee_x_m"], d["ee_y_m"], color="tab:blue", linewidth=1.5, label="end effector")
    for k, name in enumerate(trace.waypoint_names):
        arm = d.get(f"arm_{name}_xy_m")
        if arm is not None:
            ax.plot(arm[:, 0], arm[:, 1], "-o", color="0.35", linewidth=2.5, markersize=4,
                    label="arm at waypoint" if k == 0 else None)
        ax.plot(d["waypoint_x_m"][k], d["waypoint_y_m"][k], "x", color="tab:red", markersize=10,
                markeredgewidth=2, label="waypoint" if k == 0 else None)
        ax.annotate(f"WP-{name}", (d["waypoint_x_m"][k], d["waypoint_y_m"][k]), textcoords="offset points",
                    xytext=(6, 6))
    ax.plot([0.0], [0.0], "s", color="k", markersize=6)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("(a) end-effector path")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")

    # (d) torques
    ax = fig.add_subplot(gs[0, 1])
    ax.plot(t, d["tau1_nm"], label=r"$\tau_1$")
    ax.plot(t, d["tau2_nm"], label=r"$\tau_2$")
    _mark_events(ax, trace, label=True)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("torque (N m)")
    ax.set_title("(d) torques")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")

    # (b), (c): angle with reference, velocity with +-l (bounds) and +-eta (manifolds), dashed
    for j, panel in ((1, "b"), (2, "c")):
        row = j
        ax = fig.add_subplot(gs[row, 0])
        ax.plot(t, d[f"q{j}_deg"], label=f"$q_{j}$")
        ax.plot(t, d[f"w{j}_deg"], "--", color="k", linewidth=1.0, label=f"reference $w_{j}$")
        _mark_events(ax, trace, label=(j == 1))
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"$q_{j}$ (deg)")
        ax.set_title(f"({panel}) joint {j}: angle")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")

        ax = fig.add_subplot(gs[row, 1])
        ax.plot(t, d[f"q_dot{j}_deg_s"], color="tab:blue", label=rf"$\dot q_{j}$")
        ax.plot(t, d[f"l_upper{j}_deg_s"], "--", color="tab:red", linewidth=1.0, label=r"$\pm l$ (bound)")
        ax.plot(t, -d[f"l_lower{j}_deg_s"], "--", color="tab:red", linewidth=1.0)
        ax.plot(t, d[f"eta_upper{j}_deg_s"], "--", color="tab:orange", linewidth=1.0,
                label=r"$\pm\eta$ (manifold)")
        ax.plot(t, -d[f"eta_lower{j}_deg_s"], "--", color="tab:orange", linewidth=1.0)
        _mark_events(ax, trace)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(rf"$\dot q_{j}$ (deg/s)")
        ax.set_title(f"({panel}) joint {j}: angular velocity")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    return fig


def make_modes(trace: Trace, title: Optional[str] = None) -> Figure:
    """Build the sliding-variable / active-mode figure from :func:`modes_data` (not saved): per
    joint a sliding-variable panel over an active-mode panel, two joints side by side."""
    d = modes_data(trace)
    t = d["t_s"]
    k = trace.n_joints
    labels = trace.joint_labels()
    cols = min(k, 2)
    rows = -(-k // cols)
    fig = Figure(figsize=(13.0, 7.5 * rows / (1 if rows == 1 else 1.6)), layout="constrained")
    axes = fig.subplots(2 * rows, cols, sharex=True, squeeze=False,
                        gridspec_kw={"height_ratios": [3, 1] * rows})
    if title:
        fig.suptitle(title)
    if k % cols:  # the unused cells of a last, incomplete row
        for ax in axes[2 * rows - 2:, k % cols:].ravel():
            ax.set_visible(False)
    for j in range(1, k + 1):
        r, c = 2 * ((j - 1) // cols), (j - 1) % cols
        ax = axes[r, c]
        ax.plot(t, d[f"sigma_r{j}_rad_s"], label=r"$\sigma_r$ (tracking)")
        ax.plot(t, d[f"sigma_c1{j}_rad_s"], label=r"$\sigma_{c1}$ (upper)")
        ax.plot(t, d[f"sigma_c2{j}_rad_s"], label=r"$\sigma_{c2}$ (lower)")
        ax.axhline(0.0, color="k", linewidth=0.6)
        _mark_events(ax, trace, label=(j == 1))
        ax.set_yscale("symlog", linthresh=0.01)
        ax.set_ylabel("sliding variable (rad/s)")
        ax.set_title(f"{labels[j - 1]}: sliding variables (symlog)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")

        ax = axes[r + 1, c]
        ax.step(t, d[f"mode{j}"], where="post", color="tab:purple")
        _mark_events(ax, trace)
        ax.set_yticks(sorted(MODE_LABELS), [MODE_LABELS[m] for m in sorted(MODE_LABELS)])
        ax.set_ylim(-0.5, 2.5)
        ax.set_ylabel("active mode")
        ax.set_title(f"{labels[j - 1]}: active mode")
        ax.grid(True, alpha=0.3)
        if j + cols > k:  # the lowest mode panel of its column: the time axis
            ax.set_xlabel("t (s)")
            ax.xaxis.set_tick_params(labelbottom=True)
    return fig


def make_joints(trace: Trace, velocity_limits: VelocityLimits = None, title: Optional[str] = None) -> Figure:
    """Build the N-joint velocity figure from :func:`joints_data` (not saved): one panel per
    joint, ``qdot_j`` inside its funnel ``+-l_j`` (dashed red) with the manifolds ``+-eta_j``
    (dashed orange), the joint's velocity limit ``+-limit_j`` (dashed black) where given, the
    spans in which the position limit's bound was the one in force (shaded purple), and the
    waypoint arrivals (dotted) and the payload (dash-dotted) as vertical lines."""
    d = joints_data(trace, velocity_limits)
    t = d["t_s"]
    k = trace.n_joints
    labels = trace.joint_labels()
    cols = 1 if k <= 4 else 2
    rows = -(-k // cols)
    fig = Figure(figsize=(13.0, 1.0 + 2.6 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    if title:
        fig.suptitle(title)
    for cell in range(k, rows * cols):
        axes[cell // cols, cell % cols].set_visible(False)
    span = np.array([t[0], t[-1]])
    legend: Dict[str, object] = {}  # one legend for the figure: label -> first line drawn with it
    for j in range(1, k + 1):
        ax = axes[(j - 1) // cols, (j - 1) % cols]
        first = j == 1
        ax.plot(t, d[f"q_dot{j}_rad_s"], color="tab:blue", label=r"$\dot q_j$" if first else None)
        ax.plot(t, d[f"l_upper{j}_rad_s"], "--", color="tab:red", linewidth=1.0,
                label=r"$\pm l_j$ (funnel, eq. 61)" if first else None)
        ax.plot(t, -d[f"l_lower{j}_rad_s"], "--", color="tab:red", linewidth=1.0)
        ax.plot(t, d[f"eta_upper{j}_rad_s"], "--", color="tab:orange", linewidth=1.0,
                label=r"$\pm\eta_j$ (manifold)" if first else None)
        ax.plot(t, -d[f"eta_lower{j}_rad_s"], "--", color="tab:orange", linewidth=1.0)
        limit = d.get(f"limit{j}_rad_s")
        funnel_top = float(np.nanmax(np.concatenate([d[f"l_upper{j}_rad_s"], d[f"l_lower{j}_rad_s"],
                                                     np.abs(d[f"q_dot{j}_rad_s"])])))
        if limit is not None:
            v = float(limit)
            ax.plot(span, [v, v], "--", color="k", linewidth=1.2, label="velocity limit (URDF)")
            ax.plot(span, [-v, -v], "--", color="k", linewidth=1.2)
            if math.isfinite(funnel_top) and v > 2.5 * funnel_top > 0.0:  # far above: keep the funnel readable
                ax.set_ylim(-1.3 * funnel_top, 1.3 * funnel_top)
                ax.text(0.99, 0.97, f"URDF limit +-{v:g} rad/s (off scale)", transform=ax.transAxes,
                        ha="right", va="top", fontsize="x-small")
        limited = [row[j - 1] != 0 for row in trace.position_limited] if trace.position_limited else []
        if len(limited) == len(t) and any(limited):  # the position limit's bound was the one in force
            shade = ax.fill_between(t, 0.0, 1.0, where=limited, transform=ax.get_xaxis_transform(), step="mid",
                                    color="tab:purple", alpha=0.15, linewidth=0.0)
            legend.setdefault("position limit's bound in force", shade)
        _mark_events(ax, trace, label=first)
        ax.set_ylabel(r"$\dot q$ (rad/s)")
        ax.set_title(f"{labels[j - 1]}: velocity")
        ax.grid(True, alpha=0.3)
        for line in ax.get_lines():
            name = line.get_label()
            if not name.startswith("_"):
                legend.setdefault(name, line)
    fig.legend(list(legend.values()), list(legend), loc="outside lower center", ncol=min(len(legend), 7),
               fontsize="small")
    for c in range(cols):
        visible = [axes[r, c] for r in range(rows) if axes[r, c].get_visible()]
        if visible:
            visible[-1].set_xlabel("t (s)")
            visible[-1].xaxis.set_tick_params(labelbottom=True)
    return fig


def plot_fig2(trace: Trace, path: PathLike, model: TwoLinkParams = TwoLinkParams(),
              title: Optional[str] = None) -> str:
    """Draw the paper's Fig. 2 from ``trace`` into ``path`` (png/svg/pdf by extension); return the path."""
    return save_figure(make_fig2(trace, model, title), path)


def plot_joints(trace: Trace, path: PathLike, velocity_limits: VelocityLimits = None,
                title: Optional[str] = None) -> str:
    """Draw the N-joint velocity figure (:func:`make_joints`) into ``path``; return the path."""
    return save_figure(make_joints(trace, velocity_limits, title), path)


def plot_modes(trace: Trace, path: PathLike, title: Optional[str] = None) -> str:
    """Draw sigma_r, sigma_c1, sigma_c2 and the active mode per joint into ``path``; return the path."""
    return save_figure(make_modes(trace, title), path)


def plotted_lines(fig: Figure) -> List[Tuple[str, np.ndarray, np.ndarray]]:
    """``(axes title, x, y)`` of every line in ``fig``: lets tests check what was actually drawn."""
    out: List[Tuple[str, np.ndarray, np.ndarray]] = []
    for ax in fig.axes:
        for line in ax.get_lines():
            x, y = line.get_data()
            out.append((ax.get_title(), np.asarray(x, dtype=float), np.asarray(y, dtype=float)))
    return out


def make_separation(series: Mapping[str, Sequence[float]], title: Optional[str] = None) -> Figure:
    """The separation figure of a run with people (docs/separation.md), from the per-step series
    of :class:`sim_node.loops.separation.SeparationLoop`: above, the least separation S and the
    protective distance S_p at that point's approach speed (m); below, that approach speed and the
    speed the law allows at S (m/s)."""
    t = np.asarray(series["t_s"], dtype=float)
    fig = Figure(figsize=(11.0, 6.0), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    if title:
        fig.suptitle(title)
    top.plot(t, series["separation_m"], color="tab:blue", label="least separation S")
    top.plot(t, series["protective_m"], "--", color="tab:red", label=r"$S_p(v_r)$ (ISO/TS 15066)")
    top.set_ylabel("m")
    top.legend(loc="upper right", fontsize="small")
    top.grid(True, alpha=0.3)
    bottom.plot(t, series["approach_m_s"], color="tab:blue", label=r"approach speed $v_r$ of that point")
    bottom.plot(t, series["allowed_m_s"], "--", color="tab:orange", label="allowed speed at S")
    bottom.set_ylabel("m/s")
    bottom.set_xlabel("t (s)")
    top_v = np.nanmax(np.abs(np.asarray(series["approach_m_s"], dtype=float))) if len(t) else 1.0
    if math.isfinite(top_v) and top_v > 0.0:
        bottom.set_ylim(-1.2 * top_v, 1.5 * top_v)
    bottom.legend(loc="upper right", fontsize="small")
    bottom.grid(True, alpha=0.3)
    return fig
