"""PNG figures of an installation run (the paper's Figs. 16-28 in kind)."""
import numpy as np

COMPONENTS = ("sxx", "syy", "sxy")


def _plt():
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


def calibration(path, iterations, target):
    """Averaged means and parameters per calibration iteration."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    k = np.arange(1, len(iterations) + 1)
    for j, c in ((0, "tab:blue"), (1, "tab:red"), (2, "tab:green")):
        a1.plot(k, [it[COMPONENTS[j]] / 1e6 for it in iterations], "o-", color=c, label=f"averaged {COMPONENTS[j]}")
        a1.axhline(target[j] / 1e6, color=c, ls=":", lw=1)
    a1.set_xlabel("iteration")
    a1.set_ylabel("mean averaged stress [MPa]")
    a1.legend(fontsize=8)
    a2.plot(k, [it["kn"] / 1e9 for it in iterations], "s-", color="k", label="kn [GPa]")
    a2.set_xlabel("iteration")
    a2.set_ylabel("kn [GPa]")
    b = a2.twinx()
    b.plot(k, [it["kt_kn"] for it in iterations], "^-", color="tab:purple", label="kt/kn")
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
