"""Figures of the paper's section V, drawn from a :class:`planner.admm.PlanResult`.

- Fig. 2: total residual norm against the ADMM iteration (log scale);
- Fig. 3: the CoM in the XY plane, centroidal against whole-body, iterations 1-3, over the
  footsteps drawn as oriented sole rectangles (turning walks included);
- the footsteps of a gait alone (:func:`footsteps_figure`, the README's picture);
- Fig. 4: the CoM and angular-momentum residues against time, one curve per iteration;
- a comparison of ADMM with the baselines: residual per iteration (:func:`comparison_figure`) and
  every measure of ``scripts/bench_planner.py`` per walk (:func:`methods_figure`).

matplotlib is imported lazily with the Agg backend, so the planner runs without a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import numpy as np

if TYPE_CHECKING:
    from planner.admm import PlanResult


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Lay out ``fig``, write it to ``path`` as PNG (creating its folder; atomically: a
    temporary file renamed, so an interrupted run leaves no half-written figure) and close it."""
    import os

    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")  # the suffix picks the format
    try:
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path


def _finish(fig, path: Path, xlabel: str, ylabel: str, title: str) -> Path:
    """Label a single-axes log-scale figure, save it as PNG and close it."""
    ax = fig.axes[0]
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return save_figure(fig, path, dpi=120)


def residual_figure(result: "PlanResult", path: Path) -> Path:
    """Fig. 2: the total (ρ-weighted) primal residual and the dual residual per iteration."""
    plt = _pyplot()
    iterations = [h.iteration for h in result.history]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.semilogy(iterations, [h.primal for h in result.history], "o-", label="primal ‖Φ_c − Φ_l‖_ρ")
    dual = [(h.iteration, h.dual) for h in result.history if np.isfinite(h.dual)]
    if dual:
        ax.semilogy(*zip(*dual), "s--", label="dual ‖ΔΦ_l‖_ρ")
    for name, style, color in (("primal_tolerance", ":", "C0"), ("dual_tolerance", ":", "C1")):
        level = [(h.iteration, getattr(h, name)) for h in result.history if np.isfinite(getattr(h, name))]
        if level:
            ax.semilogy(*zip(*level), style, color=color, label=f"Boyd's ε_{name.split('_')[0][:4]}")
    return _finish(fig, path, "ADMM iteration", "residual norm", "Fig. 2: consensus residual")


def sole_corners(position: np.ndarray, yaw: float, half_size: tuple[float, float]) -> np.ndarray:
    """(4, 2) corners [m, world xy] of a flat sole rectangle centred at ``position``, turned by
    ``yaw`` [rad] about z; ``half_size`` = (half length, half width)."""
    hx, hy = half_size
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return np.asarray(position)[:2] + local @ np.array([[c, s], [-s, c]])


def _draw_footsteps(ax, footsteps: np.ndarray, yaws: np.ndarray, half_size, label: bool = True) -> None:
    """Each distinct footstep as its oriented sole rectangle (left blue-grey, right red-grey),
    numbered by the step that placed it (0: where the walk starts)."""
    from matplotlib.patches import Polygon

    colors = ("tab:blue", "tab:red")
    for side in (0, 1):
        last = None
        for j in range(len(footsteps)):
            pose = (tuple(np.round(footsteps[j, side], 9)), round(float(yaws[j, side]), 9))
            if pose == last:
                continue
            last = pose
            first = label and j == 0
            ax.add_patch(Polygon(sole_corners(footsteps[j, side], yaws[j, side], half_size), closed=True,
                                 fill=False, ec=colors[side], lw=1.2,
                                 label=(("left", "right")[side] + " sole") if first else None))
            ax.text(*footsteps[j, side][:2], str(j), color=colors[side], fontsize=7, ha="center", va="center")


def com_xy_figure(result: "PlanResult", path: Path, iterations: tuple[int, ...] = (1, 2, 3),
                  sole_half_size: tuple[float, float] | None = None) -> Path:
    """Fig. 3: CoM in the XY plane, centroidal (solid) and whole-body (dashed), per iteration,
    over the footsteps as oriented sole rectangles (``sole_half_size`` [m]; None: the plan's
    own, ``reference.meta["sole_half_size"]``)."""
    plt = _pyplot()
    reference = result.reference
    if sole_half_size is None:
        if "sole_half_size" not in reference.meta:
            raise ValueError("the reference's meta has no 'sole_half_size': pass sole_half_size")
        sole_half_size = tuple(reference.meta["sole_half_size"])
    extent = np.ptp(reference.footsteps[..., :2].reshape(-1, 2), axis=0)
    fig, ax = plt.subplots(figsize=(6, 3.5) if extent[1] < 0.5 * extent[0] else (6, 5.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    _draw_footsteps(ax, reference.footsteps, reference.footstep_yaws, sole_half_size)
    for n, it in enumerate(iterations):
        if it > len(result.consensus_history):
            break
        phi_c, phi_l = result.consensus_history[it - 1]
        color = colors[n % len(colors)]
        ax.plot(phi_c.com[:, 0], phi_c.com[:, 1], "-", color=color, label=f"centroidal, it. {it}")
        ax.plot(phi_l.com[:, 0], phi_l.com[:, 1], "--", color=color, label=f"whole-body, it. {it}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Fig. 3: CoM trajectory in the XY plane")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, alpha=0.3)
    return save_figure(fig, path, dpi=120)


def footsteps_figure(gaits: Mapping[str, object], path: Path,
                     sole_half_size: tuple[float, float]) -> Path:
    """The footsteps of each :class:`planner.gait.Gait` in ``gaits`` (title: its key) as
    oriented sole rectangles of half size ``sole_half_size`` [m], numbered by step, with the swing soles' paths (dotted) and a
    heading tick every 5 knots of each swing."""
    plt = _pyplot()
    n = len(gaits)
    fig, axes = plt.subplots(1, n, figsize=(3.4 * n, 3.6), squeeze=False)
    for ax, (title, gait) in zip(axes[0], gaits.items()):
        _draw_footsteps(ax, gait.footsteps, gait.footstep_yaws, sole_half_size, label=ax is axes[0][0])
        for side, color in ((0, "tab:blue"), (1, "tab:red")):
            swing = ~gait.contacts[:, side]
            p = np.where(swing[:, None], gait.sole_positions[:, side], np.nan)
            ax.plot(p[:, 0], p[:, 1], ":", color=color, lw=0.8)
            for k in np.flatnonzero(swing)[::5]:
                yaw = gait.sole_yaws[k, side]
                d = 0.05 * np.array([np.cos(yaw), np.sin(yaw)])
                ax.plot(*np.c_[gait.sole_positions[k, side][:2], gait.sole_positions[k, side][:2] + d],
                        "-", color=color, lw=0.6)
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("x [m]")
    axes[0][0].set_ylabel("y [m]")
    axes[0][0].legend(fontsize=7, loc="best")
    return save_figure(fig, path, dpi=110)


def residue_time_figure(result: "PlanResult", path: Path) -> Path:
    """Fig. 4: ‖c − CoM(q)‖ and ‖L − L(q, v)‖ against time, one curve per iteration."""
    plt = _pyplot()
    t = result.reference.t
    fig, (ax_c, ax_l) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    cmap = plt.get_cmap("viridis")
    n = len(result.consensus_history)
    for i, (phi_c, phi_l) in enumerate(result.consensus_history):
        residual = phi_c - phi_l
        color = cmap(i / max(n - 1, 1))
        ax_c.semilogy(t, np.linalg.norm(residual.com, axis=1) + 1e-12, color=color, label=f"it. {i + 1}")
        ax_l.semilogy(t, np.linalg.norm(residual.momentum[:, 3:], axis=1) + 1e-12, color=color)
    ax_c.set_ylabel("CoM residue [m]")
    ax_l.set_ylabel("AM residue [kg m²/s]")
    ax_l.set_xlabel("time [s]")
    ax_c.set_title("Fig. 4: centroidal vs whole-body residue over time")
    ax_c.legend(fontsize=7, ncol=5)
    for ax in (ax_c, ax_l):
        ax.grid(True, which="both", alpha=0.3)
    return save_figure(fig, path, dpi=120)


def comparison_figure(results: Mapping[str, "PlanResult"], path: Path) -> Path:
    """Final residual per iteration of each method (ADMM and the two baselines)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for name, result in results.items():
        its = [h.iteration for h in result.history]
        primal = [h.primal for h in result.history]
        if len(its) == 1:  # a one-pass method: its residual as a level to compare against
            ax.axhline(primal[0], ls="--", color="gray", label=f"{name} (one pass)")
        else:
            ax.semilogy(its, primal, "o-", label=name)
    ax.set_yscale("log")
    return _finish(fig, path, "iteration", "primal residual ‖Φ_c − Φ_l‖_ρ", "ADMM against the baselines")


METHOD_PANELS = (
    # (title, value of one method's row, log scale, bound drawn as a line or None)
    ("objective (3a), l_c + l_l", lambda row: row["objective"]["total"], False, None),
    ("CoM gap [mm]", lambda row: 1e3 * row["com_gap_m"], True, None),
    ("CoM height peak to peak [cm]", lambda row: 1e2 * row["com_height_peak_to_peak_m"], False, 3.0),
    ("stance-sole drift [mm]", lambda row: 1e3 * row["stance_sole_drift_m"], True, 0.5),
    ("largest torque change between knots [N m]", lambda row: row["max_torque_jump_Nm"], False, None),
    ("wall time [s]", lambda row: row["wall_s"], True, None),
)
"""The panels of :func:`methods_figure`; the bounds are tests/test_walk_physics.py's."""


def methods_figure(table: Mapping[str, Mapping[str, Mapping]], path: Path) -> Path:
    """Every method on every walk, one panel per measure of :data:`METHOD_PANELS` (grouped bars).

    ``table[walk][method]`` is a row of ``scripts/bench_planner.py``'s comparison (its
    ``score``), or holds ``failed``: a method that failed on a walk has no bar there and an "x"
    on the axis. Dashed lines: the physics bounds a walk must meet.
    """
    plt = _pyplot()
    walks = list(table)
    methods = list(next(iter(table.values())))
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
    width = 0.8 / len(methods)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (title, value, log, bound) in zip(axes.ravel(), METHOD_PANELS):
        for j, method in enumerate(methods):
            x = np.arange(len(walks)) + (j - (len(methods) - 1) / 2) * width
            ok = [w for w in walks if "failed" not in table[w].get(method, {"failed": 1})]
            ax.bar([x[walks.index(w)] for w in ok], [value(table[w][method]) for w in ok], width,
                   label=method, color=colors[j % len(colors)])
            for w in walks:
                if w not in ok:
                    ax.plot(x[walks.index(w)], 0, "x", color="k", transform=ax.get_xaxis_transform(),
                            clip_on=False)
        if bound is not None:
            ax.axhline(bound, ls="--", color="k", lw=0.8, label="bound")
        if log:
            ax.set_yscale("log")
        ax.set_xticks(np.arange(len(walks)), walks, fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle("ADMM against the baselines, per walk (recomputed from each plan's saved q, v)")
    return save_figure(fig, path, dpi=110)


GAP_PANELS = (("CoM gap [mm]", "com_mm", 0.05),
              ("angular-momentum gap [% of its peak]", "angular_momentum_percent", 0.2),
              ("wrench gap [N, largest entry]", "wrench_N", 0.05))
"""(title, key of a :func:`gap_trajectory` point, the default physical tolerance) per panel."""


def gap_trajectory(result: "PlanResult") -> list[dict]:
    """One point per iteration of a plan: the solvers' time so far [s] (IPOPT and FDDP calls,
    cumulated) and the primal consensus gaps after it, the CoM [mm], the angular momentum [% of
    the whole-body plan's peak ‖L‖] and the largest wrench entry [N]."""
    peak = float(np.linalg.norm(result.reference.momentum[:, 3:], axis=1).max())
    out, elapsed = [], 0.0
    for record in result.history:
        elapsed += record.time_centroidal + record.time_wholebody
        out.append({"time_s": elapsed, "com_mm": 1e3 * record.com,
                    "angular_momentum_percent": 100 * record.angular_momentum / peak,
                    "wrench_N": record.wrench})
    return out


def gaps_time_figure(trajectories: Mapping[str, Mapping[str, list]], path: Path) -> Path:
    """Consensus gaps against the solvers' time, ``trajectories[walk][method]`` a
    :func:`gap_trajectory` (a one-pass method is one point): one panel per gap, one colour per
    method, one marker per walk; dashed: the default tolerance of the physical stopping test."""
    plt = _pyplot()
    walks = list(trajectories)
    methods = sorted({m for rows in trajectories.values() for m in rows})
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = "osD^v<>p*h"
    fig, axes = plt.subplots(1, len(GAP_PANELS), figsize=(16, 4.8))
    for ax, (title, key, tolerance) in zip(axes, GAP_PANELS):
        for j, method in enumerate(methods):
            for w, walk in enumerate(walks):
                points = trajectories[walk].get(method)
                if not points:
                    continue
                ax.plot([p["time_s"] for p in points], [max(p[key], 1e-6) for p in points],
                        ls="-", marker=markers[w % len(markers)], ms=3.5, lw=1, color=colors[j % len(colors)],
                        label=f"{method}" if w == 0 else None)
        ax.axhline(tolerance, ls="--", color="k", lw=0.8, label="tolerance")
        ax.set_yscale("log")
        ax.set_xlabel("solver time [s]")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, title="markers: " + ", ".join(f"{markers[w]} {walk}" for w, walk in enumerate(walks)),
                   title_fontsize=7)
    fig.suptitle("What each method buys per second of solver time (primal consensus gaps after each iteration)")
    return save_figure(fig, path, dpi=110)


def write_figures(result: "PlanResult", folder: Path, baselines: Mapping[str, "PlanResult"] | None = None
                  ) -> list[Path]:
    """Write Figs. 2-4 (and the comparison when ``baselines`` is given) as PNG files in ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [residual_figure(result, folder / "fig2_residual.png"),
             com_xy_figure(result, folder / "fig3_com_xy.png"),
             residue_time_figure(result, folder / "fig4_residue_time.png")]
    if baselines:
        paths.append(comparison_figure({"admm": result, **baselines}, folder / "methods_comparison.png"))
    return paths


def mpc_consensus_figure(cycles: Mapping[str, Mapping[str, list]], offline: Mapping[str, float],
                         path: Path) -> Path:
    """The receding horizon's consensus per cycle (:mod:`planner.mpc`): for each variant of
    ``cycles`` (name -> {"time": [s], "com": [m], "wrench": [N]}, the primal gaps of each
    cycle's horizon) the CoM and wrench gaps against walk time, log scale, with the offline
    plan's gaps at ADMM iteration 10 (``offline``: {"com", "wrench"}) and twice them."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, part, unit, scale in ((axes[0], "com", "mm", 1e3), (axes[1], "wrench", "N", 1.0)):
        for name, row in cycles.items():
            ax.semilogy(row["time"], scale * np.asarray(row[part]), marker=".", label=name)
        ax.axhline(2 * scale * offline[part], color="k", ls="--", lw=0.8, label="2 x offline plan, iteration 10")
        ax.set_xlabel("walk time of the re-plan [s]")
        ax.set_ylabel(f"{'CoM' if part == 'com' else 'wrench'} gap over the horizon [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Receding-horizon consensus, one ADMM iteration a cycle: shifted against zeroed duals")
    return save_figure(fig, path)
