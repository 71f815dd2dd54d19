"""Every PNG figure insitu draws, with one matplotlib set-up.

The installation's figures (the paper's Figs. 9, 12, 16-28 in kind), the
packing's histograms, the speed-accuracy and stability charts.
"""
import numpy as np

from dem.stress import COMPONENTS


def _plt():
    """matplotlib's pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def stress_histograms(path, micro, averaged, target, title):
    """Histograms of micro and averaged sxx, syy [MPa] with the target mean (Figs. 19, 26-28)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, j in zip(axes, (0, 1)):
        mi = micro[:, j] / 1e6
        av = averaged[~np.isnan(averaged[:, j]), j] / 1e6
        lo, hi = np.percentile(mi, [0.5, 99.5])
        bins = np.linspace(min(lo, av.min()), max(hi, av.max()), 60)
        ax.hist(mi, bins=bins, alpha=0.5, label="micro", color="tab:blue")
        ax.hist(av, bins=bins, alpha=0.7, label="averaged (RVE)", color="tab:orange")
        ax.axvline(target[j] / 1e6, color="k", lw=1.5, label="target")
        ax.set_xlabel(f"{COMPONENTS[j]} [MPa]")
        ax.set_ylabel("particles")
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def stress_history(path, time, tracked, loading_time, particle, target):
    """Micro stress of one particle during loading and relaxation (Figs. 16, 22, 23)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    t = np.asarray(time) * 1e3
    s = np.asarray(tracked).reshape(len(t), -1)
    for j, c in ((0, "tab:blue"), (1, "tab:red")):
        ax.plot(t, s[:, j] / 1e6, color=c, label=f"{COMPONENTS[j]} micro")
        ax.axhline(target[j] / 1e6, color=c, ls=":", lw=1)
    ax.axvline(loading_time * 1e3, color="0.5", ls="--", lw=1, label="end of loading")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("stress [MPa]")
    ax.set_title(f"micro stress of particle {particle}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def calibration(path, steps, target):
    """Averaged means and parameters per calibration step (:class:`coupling.physics.calibration.CalibrationStep`)."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    k = np.arange(1, len(steps) + 1)
    for j, c in ((0, "tab:blue"), (1, "tab:red"), (2, "tab:green")):
        a1.plot(k, [st.averaged[j] / 1e6 for st in steps], "o-", color=c, label=f"averaged {COMPONENTS[j]}")
        a1.axhline(target[j] / 1e6, color=c, ls=":", lw=1)
    a1.set_xlabel("iteration")
    a1.set_ylabel("mean averaged stress [MPa]")
    a1.legend(fontsize=8)
    a2.plot(k, [st.kn / 1e9 for st in steps], "s-", color="k", label="kn [GPa]")
    a2.set_xlabel("iteration")
    a2.set_ylabel("kn [GPa]")
    b = a2.twinx()
    b.plot(k, [st.kt_kn for st in steps], "^-", color="tab:purple", label="kt/kn")
    b.set_ylabel("kt/kn")
    a2.set_xticks(k)
    a1.set_xticks(k)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def rve_study(path, factors, values, target):
    """Averaged stress at a cluster of neighbouring particles against r_RVE / r_max (Fig. 17)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    v = np.asarray(values)                          # (factors, particles, 3)
    for ax, j in zip(axes, (0, 1)):
        for p in range(v.shape[1]):
            ax.plot(factors, v[:, p, j] / 1e6, "o-", ms=3, lw=1)
        ax.axhline(target[j] / 1e6, color="k", ls=":", lw=1, label="target")
        ax.axvline(4.0, color="0.6", ls="--", lw=1)
        ax.set_xlabel("r_RVE / r_max")
        ax.set_ylabel(f"averaged {COMPONENTS[j]} [MPa]")
    axes[0].legend(fontsize=8)
    fig.suptitle("RVE size study: a cluster of neighbouring particles")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def radius_histogram(path, r, title="Particle radii"):
    """PNG histogram of radii in mm (the paper's Figs. 12a and 30a)."""
    plt = _plt()

    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
    ax.hist(np.asarray(r) * 1e3, bins=40, color="0.4", edgecolor="white")
    ax.set_xlabel("radius [mm]")
    ax.set_ylabel("particles")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def contact_directions(path, x, pi, pj, bins=36, title="Contact directions"):
    """PNG polar histogram of contact-normal directions over [0, 2 pi) (Figs. 12b, 30b)."""
    plt = _plt()

    d = x[pj] - x[pi]
    ang = np.arctan2(d[:, 1], d[:, 0])
    ang = np.concatenate([ang, ang + np.pi]) % (2 * np.pi)
    counts, edges = np.histogram(ang, bins=bins, range=(0, 2 * np.pi))
    fig = plt.figure(figsize=(4, 4), dpi=120)
    ax = fig.add_subplot(projection="polar")
    ax.bar(edges[:-1], counts, width=edges[1] - edges[0], align="edge", color="0.4", edgecolor="white")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def pareto(rows, x="seconds", y="method_field_error"):
    """Indices of the rows no other row beats in both ``x`` and ``y`` (smaller is better), by ``x``."""
    order = sorted(range(len(rows)), key=lambda i: (rows[i][x], rows[i][y]))
    front, best = [], np.inf
    for i in order:
        if rows[i][y] < best:
            front.append(i)
            best = rows[i][y]
    return front


#: the speed-accuracy chart's panels: (row key, y label)
TRADEOFF_PANELS = (
    ("field_error_rms", "field error rms against the target\n(RVE-averaged stress, per particle) / ||target||"),
    ("relative_error", "error of the averaged means\nagainst the target / ||target||"),
    ("method_field_error", "rms deviation from the static\nequilibrium of the same packing / ||target||"),
)


def tradeoff(path, rows, floor=1e-5, panels=TRADEOFF_PANELS):
    """Wall time (log x) against error (log y), one panel per error of ``panels``: a marker per method,
    the Pareto front drawn and labelled. The first two measure accuracy against the target (what the
    user gets, static included); the last the deviation from the static solve of the same packing (what
    the explicit method itself costs; static is 0 there by construction, drawn at ``floor``)."""
    plt = _plt()

    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 6), squeeze=False)
    for ax, (y, label) in zip(axes[0], panels):
        _tradeoff_panel(ax, rows, y, floor)
        ax.set_ylabel(label)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Speed against accuracy of the installation methods (Pareto fronts: dashed all, dotted explicit)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _tradeoff_panel(ax, rows, y, floor):
    markers = {"static": "s", "A": "o", "B": "^"}
    rows = [r for r in rows if r.get(y) is not None]
    for scene in sorted({r["scene"] + f" ({r['particles']} discs)" for r in rows}):
        sub = [r for r in rows if r["scene"] + f" ({r['particles']} discs)" == scene]
        for m in markers:
            pts = [r for r in sub if r["method"] == m]
            if pts:
                ax.scatter([p["seconds"] for p in pts], [max(p[y], floor) for p in pts], marker=markers[m],
                           label=f"{m}, {scene}", alpha=0.8)
        explicit = [r for r in sub if r["method"] != "static"]
        for group, style in ((sub, "k--"), (explicit, "k:")):       # the front, and that of the explicit runs
            front = [group[i] for i in pareto(group, y=y)] if group else []
            ax.plot([p["seconds"] for p in front], [max(p[y], floor) for p in front], style, lw=0.8)
            for p in front:
                ax.annotate(f"{p['method']}: {p['variant']}", (p["seconds"], max(p[y], floor)), fontsize=6,
                            xytext=(4, 4), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of the installation [s] (packing excluded)")
    ax.grid(True, which="both", alpha=0.3)


def stability(path, rows):
    """Time-step factor against damping: the error where stable, a cross where the run blew up."""
    from matplotlib.colors import LogNorm

    plt = _plt()

    def case(r):
        return r.get("case", "installation"), r["alpha"], r["xi"]

    cases = list(dict.fromkeys(case(r) for r in rows))
    fig, ax = plt.subplots(figsize=(8, 2.0 + 0.6 * len(cases)))
    ok = [r for r in rows if r["stable"] and r["method_field_error"] is not None]
    sc = ax.scatter([r["dt_safety"] for r in ok], [cases.index(case(r)) for r in ok],
                    c=[max(r["method_field_error"], 1e-6) for r in ok], norm=LogNorm(), s=160, cmap="viridis",
                    edgecolors=["k" if r["quasi_static"] else "r" for r in ok])
    bad = [r for r in rows if not r["stable"]]
    ax.scatter([r["dt_safety"] for r in bad], [cases.index(case(r)) for r in bad], marker="x",
               s=120, c="r", label="instability detected (exit 4)")
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_yticks(range(len(cases)), [f"{c}: alpha {a:g}, xi {x:g}" for c, a, x in cases])
    ax.set_xscale("log")
    ax.set_xticks([0.5, 0.8, 1.0, 1.5, 2.0], ["0.5", "0.8", "1", "1.5", "2"])
    ax.set_xticks([], minor=True)
    ax.set_ylim(-0.5, len(cases) - 0.5)
    ax.set_xlabel("time step / stable limit of that damping (dt_safety)")
    fig.colorbar(sc, ax=ax, label="installation: rms deviation from the static equilibrium / ||target||;\n"
                 "coupled: rms convergence deviation from the reference run / crown's")
    ax.set_title("Where the explicit method fails (red edge: no quasi-static state in the time allowed)", fontsize=9)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.15))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def relations(table, path, reference=True):
    """E/kn and nu against kt/kn with error bars over seeds (the paper's Fig. 9).

    Parameters
    ----------
    table : dict
        :func:`dem.calibrate.relations` or :func:`dem.calibrate.load_table`.
    path : path
        PNG file to write.
    reference : bool
        Also draw the hexagonal lattice's closed form and the paper's quoted
        point (kt/kn = 0.2: E/kn = 1.03, nu = 0.19).
    """
    from dem.calibrate import lattice_moduli, table_arrays

    plt = _plt()
    t = table_arrays(table)
    kt = t["kt_kn"]
    fig = plt.figure(figsize=(9.0, 3.8), dpi=120)
    fine = np.linspace(kt.min(), kt.max(), 200)
    lattice = lattice_moduli(fine)
    for k, (key, label) in enumerate((("E_over_kn", "E / k_n"), ("nu", "ν (plane strain)"))):
        ax = fig.add_subplot(1, 2, k + 1)
        ax.errorbar(kt, t[key]["mean"], yerr=t[key]["std"], fmt="o-", ms=3, capsize=2,
                    label=f"packings ({len(t[key]['per_seed'])} seeds)")
        if reference:
            ax.plot(fine, lattice[key], "--", color="0.5", label="hexagonal lattice")
            ax.plot([0.2], [1.03 if key == "E_over_kn" else 0.19], "s", color="C3",
                    label="Rojek et al. 2013, Fig. 9")
        ax.set_xlabel("k_t / k_n")
        ax.set_ylabel(label)
        ax.set_title(("(a) Young's modulus", "(b) Poisson's ratio")[k])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def ground_reaction(path, lambdas, convergence, p0, title):
    """The ground reaction curves: support pressure λ p0 [MPa] against the wall's convergence [mm].

    Parameters
    ----------
    lambdas : (s,) float
        Support fraction of each stage (1, the installed state, is added).
    convergence : dict of str -> (s,) float
        Inward wall displacement per probe and stage [m].
    p0 : dict of str -> float
        The virgin normal traction on the wall at each probe [Pa].
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    lam = np.concatenate([[1.0], np.asarray(lambdas, float)])
    for name, style in (("crown", "o-"), ("invert", "v-"), ("left", "s--"), ("right", "d--")):
        if name not in convergence:
            continue
        u = np.concatenate([[0.0], np.asarray(convergence[name], float)]) * 1e3
        ax.plot(u, lam * p0[name] / 1e6, style, label=f"{name} (p0 = {p0[name] / 1e6:.3g} MPa)")
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("wall convergence, inward [mm]")
    ax.set_ylabel("support pressure λ p0 [MPa]")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scale(path, rows, exponents):
    """Each stage's time [s] against the disc count, log-log, with the fitted exponents and a slope-1 guide.

    Parameters
    ----------
    rows : list of dict
        ``particles``, ``packing_s``, ``install_s``, ``total_s`` per size.
    exponents : dict of str -> float or None
        The fitted exponent of each time key.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    n = np.array([r["particles"] for r in rows], float)
    for key, label, style in (("packing_s", "packing", "o-"), ("install_s", "static installation with calibration",
                                                                    "s-"), ("total_s", "total", "d-")):
        b = exponents.get(key)
        ax.loglog(n, [r[key] for r in rows], style, label=label + ("" if b is None else f" (N^{b:.2f})"))
    if len(n):
        t = rows[0]["total_s"]
        ax.loglog(n, t * n / n[0], ":", color="0.5", label="∝ N")
    ax.set_xlabel("discs N")
    ax.set_ylabel("time [s]")
    ax.set_title("insitu bench scale: a square of discs of 1 cm")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
