"""Figures with matplotlib (the optional extra ``plot``; imported only here, lazily).

* :func:`plot_results`: the outline (inflections and vertices marked), the
  candidates of localizations (numbered, best highlighted, start -> end along the
  traversed segments), grasp plans (targets, chord, friction cones, rolling
  paths), and a second panel with the curvature profile kappa(s) and the
  traversed arc-length intervals shaded.
* :func:`plot_log`: the recording itself -- u and finger angle over time per
  finger, with the readings used marked.

Files are written through :func:`tactloc.io.results.atomic_output`; the format
follows the file name (png, svg, pdf).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tactloc.errors import TactlocError
from tactloc.geometry.features import Features
from tactloc.geometry.profile import Profile
from tactloc.grasp.plan import GraspPlan
from tactloc.localize.result import Localization
from tactloc.reports import AdvisedRolls, LocalizationReport, PlanReport
from tactloc.series import TactileLog

__all__ = ["FORMATS", "plot_log", "plot_results"]

#: File formats written (by the output's suffix).
FORMATS = ("png", "svg", "pdf")


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise TactlocError(
            "plotting needs matplotlib: install the extra with `pip install 'tactloc[plot]'`"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _format(output: str | Path) -> str:
    suffix = Path(output).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise TactlocError(
            f"{output}: unknown figure format {suffix!r}; name the file .png, .svg or .pdf"
        )
    return suffix


def _save(fig: Any, output: str | Path) -> None:
    from tactloc.io.output import atomic_output

    fmt = _format(output)
    with atomic_output(output, binary=True) as fh:
        fig.savefig(fh, format=fmt, dpi=130, bbox_inches="tight")


def _arc(profile: Profile, a: float, b: float, samples: int = 200) -> np.ndarray:
    return np.asarray(profile.point(np.linspace(a, b, samples)))


def _forward(a: float, b: float, perimeter: float) -> float:
    """b as a value after a along the direction of travel (the shorter way round)."""
    d = (b - a) % perimeter
    return a + d if d <= perimeter / 2 else a + d - perimeter


def plot_results(
    profile: Profile,
    features: Features,
    shape_name: str,
    results: Sequence[LocalizationReport | PlanReport | AdvisedRolls],
    output: str | Path,
) -> None:
    """The outline with localizations and grasp plans, and the curvature profile."""
    plt = _pyplot()
    _format(output)
    p = profile.perimeter
    fig, (ax, axk) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1.1, 1]})
    pts = np.asarray(profile.points)
    ax.plot(np.r_[pts[:, 0], pts[0, 0]], np.r_[pts[:, 1], pts[0, 1]], color="0.2", lw=1.2)
    start = profile.point(np.array([0.0]))[0]
    ax.plot(*start, marker="o", color="0.2", ms=4)
    ax.annotate("s = 0", start, textcoords="offset points", xytext=(5, 5), fontsize=8)
    if features.inflections.size:
        q = profile.point(features.inflections)
        ax.plot(q[:, 0], q[:, 1], "x", color="tab:purple", ms=6, label="inflections")
    if features.vertices.size:
        q = profile.point(features.vertices)
        ax.plot(q[:, 0], q[:, 1], "d", color="tab:olive", ms=4, label="vertices")
    s = np.asarray(profile.s)
    axk.plot(s, profile.kappa, color="0.2", lw=1)
    axk.axhline(0, color="0.7", lw=0.6)
    colors = ["tab:red", "tab:blue"]
    for item in results:
        if isinstance(item, LocalizationReport):
            _draw_localization(profile, ax, axk, item.result, colors)
        elif isinstance(item, PlanReport):
            _draw_plan(profile, ax, axk, item.plan, colors)
        else:
            _draw_advice(profile, ax, axk, item, colors)
    ax.set_aspect("equal")
    ax.set_title(f"{shape_name}: perimeter {p * 1000:.2f} mm")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=7, framealpha=0.6)
    axk.set_xlabel("arc length s (m)")
    axk.set_ylabel("curvature kappa (1/m)")
    axk.set_xlim(0, p)
    axk.set_title("curvature profile, traversed intervals shaded")
    _save(fig, output)
    plt.close(fig)


def _shade(profile: Profile, axk: Any, a: float, b: float, color: str, alpha: float) -> None:
    p = profile.perimeter
    lo, hi = min(a, b), max(a, b)
    for off in (-p, 0.0, p):  # an interval that wraps past s = 0 shows at both ends
        x0, x1 = lo + off, hi + off
        if x1 > 0 and x0 < p:
            axk.axvspan(max(x0, 0), min(x1, p), color=color, alpha=alpha, lw=0)


def _draw_localization(
    profile: Profile, ax: Any, axk: Any, loc: Localization, colors: list[str]
) -> None:
    p = profile.perimeter
    for rank, cand in reversed(list(enumerate(loc.candidates))):  # best drawn last, on top
        best = rank == 0
        alpha = 1.0 if best else 0.35
        for k in cand.contacts:
            a = k.s_start
            b = _forward(a, k.s_end, p)
            col = colors[k.finger % 2]
            seg = _arc(profile, a, b)
            ax.plot(
                seg[:, 0],
                seg[:, 1],
                color=col,
                lw=4 if best else 2,
                alpha=alpha,
                label=f"finger {k.finger} (best)" if best else None,
                solid_capstyle="round",
            )
            ax.annotate(
                "",
                xy=seg[-1],
                xytext=seg[max(len(seg) - 12, 0)],
                arrowprops={"arrowstyle": "->", "color": col, "alpha": alpha, "lw": 1.5},
            )
            ax.plot(*seg[0], "o", color=col, ms=4, alpha=alpha)
            ax.annotate(
                str(rank + 1),
                seg[len(seg) // 2],
                fontsize=7,
                alpha=alpha,
                textcoords="offset points",
                xytext=(4, 4),
            )
            _shade(profile, axk, a, b, col, 0.35 if best else 0.08)


def _draw_advice(
    profile: Profile, ax: Any, axk: Any, advice: AdvisedRolls, colors: list[str]
) -> None:
    """The advised roll from every candidate's current contact, dashed."""
    first = True
    pts = np.asarray(profile.points)
    lift = 0.03 * float(np.max(np.ptp(pts, axis=0)))  # drawn just outside the outline
    for ends in advice.ends:
        for finger, length in advice.rolls:
            a = ends[finger]
            ev = profile.evaluate(np.linspace(a, a + length, 80))
            seg = ev.point + lift * ev.normal_out
            col = colors[finger % 2]
            ax.plot(
                seg[:, 0], seg[:, 1], color=col, lw=1.6, ls="--",
                label="advised roll" if first else None,
            )  # fmt: skip
            ax.annotate(
                "",
                xy=seg[-1],
                xytext=seg[max(len(seg) - 8, 0)],
                arrowprops={"arrowstyle": "-|>", "color": col, "lw": 1.2},
            )
            _shade(profile, axk, a, a + length, col, 0.15)
            first = False
    if advice.summary:
        ax.text(0.5, -0.19, advice.summary, transform=ax.transAxes, ha="center", fontsize=7,
                wrap=True)  # fmt: skip


def _draw_plan(profile: Profile, ax: Any, axk: Any, plan: GraspPlan, colors: list[str]) -> None:
    half = math.atan(plan.friction)
    targets = sorted(plan.targets, key=lambda t: t.finger)
    tp = np.array([t.point for t in targets])
    ax.plot(tp[:, 0], tp[:, 1], color="tab:green", lw=1.2, ls="--", label="grasp chord")
    width = float(np.linalg.norm(tp[1] - tp[0]))
    for t in targets:
        ev = profile.evaluate(np.array([t.s]))
        nin = np.array([-math.sin(ev.psi[0]), math.cos(ev.psi[0])])
        for sgn in (-1, 1):  # the friction cone's two edges
            c, sn = math.cos(sgn * half), math.sin(sgn * half)
            edge = np.array([c * nin[0] - sn * nin[1], sn * nin[0] + c * nin[1]])
            ax.plot(
                *np.c_[t.point, np.asarray(t.point) + 0.25 * width * edge],
                color="tab:green",
                lw=0.8,
            )
        ax.plot(*t.point, "*", color="tab:green", ms=11)
    for ctrl in plan.controls:
        col = colors[ctrl.finger % 2]
        centre = np.asarray(ctrl.centre)
        ax.plot(
            centre[:, 0],
            centre[:, 1],
            color=col,
            lw=1,
            ls=":",
            label=f"finger {ctrl.finger} centre path",
        )
        s = np.unwrap(np.asarray(ctrl.s), period=profile.perimeter)
        path = profile.point(s)
        ax.plot(path[:, 0], path[:, 1], color=col, lw=3, alpha=0.6)
        for k in (0, -1):
            circ = np.linspace(0, 2 * math.pi, 60)
            ax.plot(
                centre[k, 0] + ctrl.radius * np.cos(circ),
                centre[k, 1] + ctrl.radius * np.sin(circ),
                color=col,
                lw=0.8,
                alpha=0.5 if k == 0 else 1.0,
            )
        _shade(profile, axk, float(s[0]), float(s[-1]), col, 0.3)


def plot_log(log: TactileLog, readings_t: np.ndarray | None, output: str | Path) -> None:
    """u and finger angle over time per finger, readings marked."""
    plt = _pyplot()
    _format(output)
    n = len(log.fingers)
    fig, axes = plt.subplots(2, n, figsize=(6 * n, 6), squeeze=False, sharex=True)
    ref = log.t_ref_ns
    for i, f in enumerate(log.fingers):
        tu = (f.u.t_ns - ref) / 1e9
        ta = (f.angle.t_ns - ref) / 1e9
        axes[0, i].plot(tu, f.u.value, ".", ms=2, color="tab:red")
        axes[1, i].plot(ta, f.angle.value, ".", ms=2, color="tab:blue")
        if readings_t is not None and readings_t.size:
            for ax, t, v in ((axes[0, i], tu, f.u.value), (axes[1, i], ta, f.angle.value)):
                ax.plot(
                    readings_t, np.interp(readings_t, t, v), "|", color="k", ms=6, label="readings"
                )
        axes[0, i].set_title(f"finger {i} (radius {log.setup.radii[i] * 1000:g} mm)")
        axes[0, i].set_ylabel("u (rad, unwrapped)")
        axes[1, i].set_ylabel("finger angle (rad, unwrapped)")
        axes[1, i].set_xlabel("t (s after the first finger sample)")
    axes[0, 0].legend(loc="best", fontsize=7)
    fig.suptitle(
        f"{log.source}: {n} finger(s), object {'free' if log.setup.object_free else 'stationary'}"
    )
    _save(fig, output)
    plt.close(fig)
