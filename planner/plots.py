"""Figures of the paper's section V, drawn from a :class:`planner.admm.PlanResult`.

- Fig. 2: total residual norm against the ADMM iteration (log scale);
- Fig. 3: the CoM in the XY plane, centroidal against whole-body, iterations 1-3;
- Fig. 4: the CoM and angular-momentum residues against time, one curve per iteration;
- a comparison of ADMM with the hierarchical and direct-feedback baselines.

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


def _finish(fig, path: Path, xlabel: str, ylabel: str, title: str) -> Path:
    """Label a single-axes log-scale figure, save it as PNG and close it."""
    import matplotlib.pyplot as plt

    ax = fig.axes[0]
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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


def com_xy_figure(result: "PlanResult", path: Path, iterations: tuple[int, ...] = (1, 2, 3)) -> Path:
    """Fig. 3: CoM in the XY plane, centroidal (solid) and whole-body (dashed), per iteration."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    footsteps = result.reference.footsteps.reshape(-1, 3)
    ax.plot(footsteps[:, 0], footsteps[:, 1], "ks", mfc="none", ms=8, label="footsteps")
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
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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


def methods_figure(table: Mapping[str, Mapping[str, Mapping[str, float]]], path: Path) -> Path:
    """Final primal residual and CoM gap of each method on each walk (grouped bars, log scale).

    ``table[walk][method]`` holds ``primal_final`` and ``com_max_m_final`` (as written by
    ``scripts/bench_planner.py``), or ``failed``: a method that failed on a walk has no bar
    there and an "x" on the axis.
    """
    plt = _pyplot()
    walks = list(table)
    methods = list(next(iter(table.values())))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    width = 0.8 / len(methods)
    for j, method in enumerate(methods):
        x = np.arange(len(walks)) + (j - (len(methods) - 1) / 2) * width
        ok = [w for w in walks if "failed" not in table[w].get(method, {"failed": 1})]
        xs = [x[walks.index(w)] for w in ok]
        bars = axes[0].bar(xs, [table[w][method]["primal_final"] for w in ok], width, label=method)
        axes[1].bar(xs, [1e3 * table[w][method]["com_max_m_final"] for w in ok], width,
                    color=bars.patches[0].get_facecolor() if bars.patches else None)
        for ax in axes:
            for w in walks:
                if w not in ok:
                    ax.plot(x[walks.index(w)], 0, "x", color="k", transform=ax.get_xaxis_transform(),
                            clip_on=False)
    for ax, label in zip(axes, ("final primal residual ‖Φ_c − Φ_l‖_ρ", "final CoM gap [mm]")):
        ax.set_yscale("log")
        ax.set_xticks(np.arange(len(walks)), walks)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("ADMM against the baselines, per walk")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
