"""The figures of docs/benchmarks.md (docs/figures/*.png), one per suite that has one."""
from __future__ import annotations

from pathlib import Path

from .acceptance import TARGETS


def figures(results: dict, folder: Path) -> list[Path]:
    """Every figure whose suite has results, written into `folder`; their paths."""
    import matplotlib
    matplotlib.use("Agg")

    folder.mkdir(parents=True, exist_ok=True)
    written = [_throughput_figure(results, folder), _scaling_figure(results, folder),
               _spread_figure(results, folder), _generality_figure(results, folder)]
    return [path for path in written if path is not None]


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _throughput_figure(results: dict, folder: Path) -> Path | None:
    import matplotlib.pyplot as plt

    tp = (results.get("throughput") or {}).get("scenarios")
    if not tp:
        return None
    fig, ax = plt.subplots(figsize=(9.5, 4))
    kinds = [("reference", "reference (geomdl, per candidate)"),
             ("numpy", "numpy, P per call"),
             ("batched_p1", "compiled, 1 per call"), ("in_solver", "in LSHADE-COP run"),
             ("batched", "compiled, P per call")]
    kinds = [(k, label) for k, label in kinds if all(tp[n].get(k) for n in tp)]
    width = 0.8 / len(kinds)
    names = list(tp)
    for k, (key, label) in enumerate(kinds):
        vals = [tp[n][key]["median"] for n in names]
        lo = [v - tp[n][key]["min"] for v, n in zip(vals, names)]
        hi = [tp[n][key]["max"] - v for v, n in zip(vals, names)]
        ax.bar([i + (k - (len(kinds) - 1) / 2) * width for i in range(len(names))], vals, width,
               yerr=[lo, hi], label=label, capsize=2)
    for i, n in enumerate(names):
        goal = TARGETS["ratio"] * tp[n]["reference"]["median"]
        ax.hlines(goal, i - 0.4, i + 0.4, colors="black", linestyles="--", lw=1,
                  label=f"target: {TARGETS['ratio']:.0f}x reference" if i == 0 else None)
        ax.annotate(f"{tp[n]['ratio']['median']:.0f}x", (i + (len(kinds) - 1) / 2 * width,
                    tp[n]["batched"]["median"]), ha="center", va="bottom", fontsize=9)
    ax.set_yscale("log")
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("fitness evaluations per CPU second")
    ax.set_title("Evaluation throughput (target: compiled >= "
                 f"{TARGETS['ratio']:.0f}x reference)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(fig, folder / "bench_throughput.png")


def _scaling_figure(results: dict, folder: Path) -> Path | None:
    import matplotlib.pyplot as plt

    sc = results.get("scaling")
    if not (sc and sc.get("rows")):
        return None
    rows = sc["rows"]
    ns = [r["n"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    panels = [("wall_per_epoch_s", "wall time per epoch (s)", 2),
              ("cpu_per_epoch_s", "CPU time per epoch, all processes (s)", 2),
              ("evals_per_s", "fitness evaluations per second (wall)", -1)]
    for ax, (key, label, power) in zip(axes, panels):
        m = [r[key]["median"] for r in rows]
        lo = [(v - r[key]["min"]) if v is not None else 0 for v, r in zip(m, rows)]
        hi = [(r[key]["max"] - v) if v is not None else 0 for v, r in zip(m, rows)]
        ax.errorbar(ns, m, yerr=[lo, hi], marker="o", capsize=3, label="measured")
        anchor = next(((n, v) for n, v in zip(ns, m) if v), None)
        if anchor:
            n0, v0 = anchor
            ref = [v0 * (n / n0) ** power for n in ns]
            ax.plot(ns, ref, "--", color="grey", label=f"N^{power} from N={n0}")
        if key != "evals_per_s":
            if key == "wall_per_epoch_s" and any(r["n"] == 64 for r in rows):
                ax.axhline(TARGETS["n64_s"] / 20, color="red", lw=0.8, ls=":",
                           label="N=64 target (120 s / 20 epochs)")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xticks(ns, [str(n) for n in ns])
        ax.set_xlabel("robots N")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Scaling (parallel schedule, zenoh, generated scenarios)")
    return _save(fig, folder / "bench_scaling.png")


def _spread_figure(results: dict, folder: Path) -> Path | None:
    import matplotlib.pyplot as plt

    sp = results.get("spread")
    if not (sp and any("mean_length_cm" in v for v in sp["summary"].values())):
        return None
    names = [n for n, v in sp["summary"].items() if "mean_length_cm" in v]
    fig, axes = plt.subplots(1, len(names), figsize=(6.5 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names):
        v = sp["summary"][name]
        mine = [r for r in sp["rows"] if r["scenario"] == name and r["feasible"]]
        seeds = [r["seed"] for r in mine]
        ax.plot(seeds, [r["sum_length_cm"] for r in mine], "o", color="tab:blue",
                label="one run (seed)")
        for k, b in enumerate(v["block_means_cm"]):
            if b is not None:
                ax.hlines(b, 5 * k + 0.6, 5 * k + 5.4, colors="tab:green", lw=2,
                          label="mean of 5 seeds" if k == 0 else None)
        ax.axhline(v["mean_length_cm"], color="black", lw=1,
                   label=f"mean of {v['feasible']} seeds")
        if v.get("paper_length_cm"):
            ax.axhline(v["paper_length_cm"], color="red", ls="--", lw=1.2,
                       label=f"paper ({v['paper_length_cm']:.2f} cm)")
        ax.set_xticks(seeds)
        ax.set_xlabel("seed")
        ax.set_ylabel("sum of path lengths (cm)")
        ax.set_title(f"{name}: summed length per seed (ring, paper budget)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, folder / "bench_spread.png")


def _generality_figure(results: dict, folder: Path) -> Path | None:
    """The instance gallery, each panel titled with its run's verdict."""
    g = results.get("generality")
    if not (g and g.get("manifest")):
        return None
    from ..generality import gallery
    solved = {r["name"]: r["solved"] for r in g.get("rows", [])}
    return gallery(g["manifest"], folder / "generality_instances.png", solved)
