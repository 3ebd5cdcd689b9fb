"""Appendix-B-style figure of a run (simulated or logged), from a CSV of the schema.

Panels: v5 and w5 (desired vs actual), wheel rates with their limits, wheel torques with
their limits, the planet-carrier path (reference and actual) and the chassis path in the
plane (equal aspect), and alpha. A firmware log that the firmware stopped on a fault
(link.STOP_FAULTS) has the instant marked on every time panel and the place on the path,
with the fault's name. Rendered with matplotlib's Agg backend (no display)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Tuple, Union

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
import numpy as np  # noqa: E402

from . import link  # noqa: E402
from .csvlog import PlotError, Run, read_run, replacing, time_axis  # noqa: E402

# Report §3.6 limits (the library's defaults; used when the binding is not available).
WHEEL_RATE_LIMIT = 25.0     # rad/s
WHEEL_TORQUE_LIMIT = 0.1165  # N m


def _limits() -> "tuple[float, float]":
    try:
        from . import model
        p = model.params()
        return p.wheel_rate_limit, p.wheel_torque_limit
    except Exception:  # the figure does not need the binding
        return WHEEL_RATE_LIMIT, WHEEL_TORQUE_LIMIT


def _limit_lines(ax: Axes, value: float, label: str) -> None:
    ax.axhline(value, color="k", ls="--", lw=0.8, label=label)
    ax.axhline(-value, color="k", ls="--", lw=0.8)


def _pair(ax: Axes, t: np.ndarray, ref: np.ndarray, act: np.ndarray, title: str,
          unit: str, actual: str = "actual") -> None:
    ax.plot(t, ref, "r--", lw=1.2, label="desired")
    ax.plot(t, act, "b-", lw=1.0, label=actual)
    ax.set_title(title, fontsize=9)
    ax.set_ylabel(unit, fontsize=8)
    ax.grid(True, lw=0.3)


MAX_MARKED_STOPS = 5  # a log of many runs: the first few stops are marked


def stop_events(run: Run) -> List[Tuple[int, List[str]]]:
    """Rows of a firmware log where the robot was running (state not Idle in the row
    before) and a fault the firmware stops on shows that the row before did not have, with
    the names of those faults; [] for other CSVs. A fault already latched when the log
    begins, or one raised while idle (a glitch on an encoder line), stopped nothing."""
    if not run.is_firmware_log or "faults" not in run or len(run["faults"]) == 0:
        return []
    state = run["state"].astype(np.int64)
    faults = np.array([link.stop_faults(int(f), int(s), int(state[i - 1]) if i else None)
                       for i, (f, s) in enumerate(zip(run["faults"], state))], dtype=np.int64)
    return [(i, link.fault_names(int(faults[i] & ~faults[i - 1])))
            for i in range(1, len(faults))
            if faults[i] & ~faults[i - 1] and state[i - 1] != link.STATE_IDLE]


def _mark_stops(time_axes: List[Axes], path_ax: Axes, run: Run, t: np.ndarray) -> None:
    events = stop_events(run)[:MAX_MARKED_STOPS]
    for i, names in events:
        label = "stopped: " + ", ".join(names)
        for ax in time_axes:
            ax.axvline(t[i], color="m", ls=":", lw=1.2,
                       label=label if ax is time_axes[0] else None)
        path_ax.plot(run["x5_m"][i:i + 1], run["y5_m"][i:i + 1], "mx", ms=8, mew=2,
                     label=label)
    if events:  # the legends again, with the stops
        time_axes[0].legend(fontsize=7, loc="best")
        path_ax.legend(fontsize=7, loc="best")


# A compared run's traces: a colour and style none of the run's own has.
OTHER_STYLE = {"color": "tab:orange", "ls": "-.", "lw": 1.0}
OTHER_CHASSIS_STYLE = {"color": "tab:purple", "ls": "-.", "lw": 1.0}


def _shown(name: str) -> str:
    """A file name as text in the figure: a '$' must not start matplotlib's mathtext."""
    return name.replace("$", r"\$")


def _names(run: Run, other: Run) -> Tuple[str, str]:
    """What tells the two runs apart in the legends: their file names, or their paths if
    the names are the same (a/run.csv and b/run.csv)."""
    a, b = run.path.name, other.path.name
    if a == b:
        a, b = str(run.path), str(other.path)
    return _shown(a), _shown(b)


def figure(run: Run, title: Optional[str] = None,
           compare: Optional[Run] = None) -> "matplotlib.figure.Figure":
    """The figure of `run`; with `compare`, that run's actual traces on the same panels
    (its own time axis: both start at their run's start)."""
    rate_lim, tau_lim = _limits()
    t = time_axis(run)
    ours, theirs = _names(run, compare) if compare is not None else ("", "")
    # ("actual: x" rather than "x": a label starting with '_' would be left out of legends)
    actual = f"actual: {ours}" if compare is not None else "actual"
    t_other = time_axis(compare) if compare is not None else t

    def other(ax: Axes, column: str, what: str = "actual") -> None:
        if compare is not None:
            ax.plot(t_other, compare[column], label=f"{what}: {theirs}", **OTHER_STYLE)

    fig = plt.figure(figsize=(15, 10))
    gs = fig.add_gridspec(3, 3, hspace=0.45, wspace=0.3)

    ax = fig.add_subplot(gs[0, 0])
    _pair(ax, t, run["v5_ref_mps"], run["v5_mps"], "planet-carrier velocity $v_5$", "m/s",
          actual)
    other(ax, "v5_mps")
    ax.legend(fontsize=7, loc="best")
    ax = fig.add_subplot(gs[0, 1])
    _pair(ax, t, run["w5_ref_radps"], run["w5_radps"], "planet-carrier angular velocity $\\omega_5$",
          "rad/s", actual)
    other(ax, "w5_radps")
    ax = fig.add_subplot(gs[0, 2])
    ax.plot(t, run["alpha_rad"], "b-", lw=1.0, label=actual)
    other(ax, "alpha_rad")
    ax.set_title("angle $\\alpha$ (planet-carrier to chassis)", fontsize=9)
    ax.set_ylabel("rad", fontsize=8)
    ax.grid(True, lw=0.3)

    for j, w in enumerate(("1", "2")):
        ax = fig.add_subplot(gs[1, j])
        _pair(ax, t, run[f"thd{w}_ref_radps"], run[f"thd{w}_radps"],
              f"wheel {w} rate $\\dot\\theta_{w}$", "rad/s", actual)
        other(ax, f"thd{w}_radps")
        _limit_lines(ax, rate_lim, f"limit ±{rate_lim:g} rad/s")
        ax.legend(fontsize=7, loc="best")
        ax = fig.add_subplot(gs[2, j])
        ax.plot(t, run[f"tau{w}_Nm"], "b-", lw=1.0,
                label=f"$\\tau_{w}$" + (f": {ours}" if compare is not None else ""))
        other(ax, f"tau{w}_Nm", f"$\\tau_{w}$")
        _limit_lines(ax, tau_lim, f"limit ±{tau_lim:g} N m")
        ax.set_title(f"wheel {w} torque $\\tau_{w}$", fontsize=9)
        ax.set_ylabel("N m", fontsize=8)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="best")

    ax = fig.add_subplot(gs[1:, 2])
    ax.plot(run["x5_ref_m"], run["y5_ref_m"], "r--", lw=1.2, label="planet-carrier, desired")
    ax.plot(run["x5_m"], run["y5_m"], "b-", lw=1.0,
            label=f"planet-carrier: {ours}" if compare is not None else "planet-carrier, actual")
    ax.plot(run["x6_m"], run["y6_m"], "g-", lw=1.0,
            label=f"chassis: {ours}" if compare is not None else "chassis")
    if compare is not None:
        ax.plot(compare["x5_m"], compare["y5_m"], label=f"planet-carrier: {theirs}",
                **OTHER_STYLE)
        ax.plot(compare["x6_m"], compare["y6_m"], label=f"chassis: {theirs}",
                **OTHER_CHASSIS_STYLE)
    if len(t):
        ax.plot(run["x5_m"][:1], run["y5_m"][:1], "ko", ms=4, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("path in the plane", fontsize=9)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best")
    if compare is not None:  # every panel says which trace is which run
        for a in fig.axes:
            a.legend(fontsize=7, loc="best")
    _mark_stops([a for a in fig.axes if a is not ax], ax, run, t)

    for a in fig.axes:
        a.tick_params(labelsize=7)
    default = _shown(run.path.name) if compare is None else f"{ours} compared with {theirs}"
    fig.suptitle(title or default, fontsize=11)
    return fig


def output_problem(out: Union[str, Path]) -> Optional[str]:
    """Why a figure cannot be written to `out` (None if it can): checked before any work,
    so that a run is not simulated or logged only to fail at the figure."""
    from matplotlib.backend_bases import FigureCanvasBase
    p = Path(out)
    # what savefig writes by extension; no figure is made (nor the caller's figures closed)
    types = FigureCanvasBase.get_supported_filetypes()
    ext = p.suffix.lower().lstrip(".")
    if p.is_dir():
        return f"{p} is a directory; give a file name such as {p / 'run.png'}"
    if ext not in types:
        return (f"{p}: the figure's type comes from the file name's extension; use one of "
                f"{', '.join('.' + t for t in sorted(types))}")
    if not p.parent.is_dir():
        return f"{p}: no directory {p.parent}"
    return None


def plot_run(run: Union[Run, str, Path], out: Union[str, Path],
             title: Optional[str] = None, compare: Optional[Run] = None) -> Path:
    """Writes the figure of a run (a Run or a CSV path) to `out` (PNG, or by extension),
    with another run's traces on it if `compare` is given."""
    r = run if isinstance(run, Run) else read_run(run)
    fig = figure(r, title, compare)
    try:
        # Drawn to a temporary file first: a figure that fails half-way (or a full disk)
        # leaves an earlier one at `out` as it was.
        with replacing(out) as tmp:
            fig.savefig(tmp, dpi=100, format=Path(out).suffix.lstrip(".").lower() or None)
    except (ValueError, RuntimeError, np.linalg.LinAlgError) as e:
        # matplotlib's mathtext errors (a title such as '$\\foo$') are ValueErrors; so are
        # axes that cannot scale to values such as 1e308 (LinAlgError for the equal aspect).
        first = str(e).strip().splitlines()
        raise PlotError(f"cannot draw the figure of {r.path}: {first[-1] if first else e} "
                        "(a title with '$' is read as mathtext; values near 1e308 cannot "
                        "be drawn)") from None
    finally:
        plt.close(fig)
    return Path(out)
