"""Statistics and tables of the interception benchmark (`simbench.envs.bench`): per agent and speed, capture
rates with Wilson 95 % score intervals (`summarize`), paired differences of capture rate between agents over the
same episodes (`paired_difference`: 95 % paired-bootstrap percentile interval, `BOOTSTRAP_RESAMPLES` resamples,
seed 0, and McNemar's discordant counts), the benchmark's targets (`evaluate_targets`: met or missed, each with its
number and interval), the Markdown tables (`format_table`, `format_matrix`) and the figure (`plot`).
Units: times in s, distances in m, box sides in px.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from chronofuse.errors import InputError
from chronofuse.fileio import atomic_write_bytes
from simbench.envs.episode import LEARNED

DESCRIPTIONS = {"gt": "(a) PN + ground truth at t", "gt-delayed": "(b) PN + ground truth delayed by Δ",
                "gt-delayed-ego": "(b*) PN + GT delayed by Δ, re-projected into the camera at t (control)",
                "gt-delayed-kalman": "(b') PN + GT delayed by Δ + image-space Kalman to t_k+Δ",
                "gt-delayed-ego-kalman": "(b'') PN + GT delayed by Δ + ego-aware (world-frame) Kalman",
                "rvt": "(c) PN + RVT (latency Δ)",
                "rvt-ego": "(c*) PN + RVT, boxes re-projected into the camera at t_k+Δ",
                "rvt-kalman": "(d) PN + RVT + image-space Kalman to t_k+Δ",
                "rvt-ego-kalman": "(d') PN + RVT + ego-aware (world-frame) Kalman",
                "chronofuse": "(e) PN + ChronoFuse_1x (predicts t_k+Δ)",
                "chronofuse-ego": "(e*) PN + ChronoFuse_1x, own ego-motion prediction replaced by the camera's",
                "chronofuse-mix": "(f) PN + ChronoFuse_Mix (predicts t_k+Δ)",
                "chronofuse-mix-ego": "(f*) PN + ChronoFuse_Mix, own ego-motion prediction replaced by the camera's",
                "chronofuse-stab": "(g) PN + ChronoFuse_1x on ego-stabilised targets, re-projected from the camera "
                                   "of t_k"}
WILSON_Z = 1.959963984540054
BOOTSTRAP_RESAMPLES = 10_000

def wilson_interval(k: int, n: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % for the default z); (0, 1) for n = 0. It holds
    k/n (exactly 0 below k = 0 and 1 above k = n, which float rounding of the closed form can miss)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return float(max(0.0, min(p, mid - half))), float(min(1.0, max(p, mid + half)))


def paired_difference(a: np.ndarray, b: np.ndarray, resamples: int = BOOTSTRAP_RESAMPLES,
                      seed: int = 0) -> dict[str, Any]:
    """Capture-rate difference mean(a) − mean(b) of two agents over the same episodes (bool arrays), its 95 %
    paired-bootstrap percentile interval and McNemar's discordant counts."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape or a.size == 0:
        raise InputError("paired_difference: need the same, non-empty episode list for both agents")
    d = a.astype(np.float64) - b.astype(np.float64)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, d.size, (resamples, d.size))
    boot = d[idx].mean(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return {"difference": float(d.mean()), "ci95": [float(lo), float(hi)],
            "only_a": int(np.sum(a & ~b)), "only_b": int(np.sum(~a & b)), "episodes": int(d.size)}


def paired_ratio(a: np.ndarray, b: np.ndarray, resamples: int = BOOTSTRAP_RESAMPLES,
                 seed: int = 0) -> dict[str, Any]:
    """Capture-rate ratio mean(a) / mean(b) of two agents over the same episodes (bool arrays) and its 95 %
    paired-bootstrap percentile interval (resamples where b captures nothing are left out of the interval)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape or a.size == 0 or not b.any():
        raise InputError("paired_ratio: need the same, non-empty episode list and a reference that captures")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, a.size, (resamples, a.size))
    num, den = a[idx].mean(axis=1), b[idx].mean(axis=1)
    ok = den > 0
    lo, hi = np.percentile(num[ok] / den[ok], [2.5, 97.5])
    return {"ratio": float(a.mean() / b.mean()), "ci95": [float(lo), float(hi)], "episodes": int(a.size)}


#: the benchmark's targets: (id, statement); `evaluate_targets` decides each from the episodes
TARGETS = (("learned-vs-oracle", "the best learned agent captures ≥ 80 % as often as the delayed oracle at 1×"),
           ("chronofuse-vs-rvt", "ChronoFuse_1x ≥ RVT at every speed, beyond the interval at the highest speed"),
           ("ego-kalman-vs-delayed", "the delayed oracle with ego-aware Kalman ≥ the delayed oracle alone at every "
                                     "speed"))
def captures(per_episode: dict[str, list[dict]], agent: str, speed: float) -> np.ndarray | None:
    """The capture flags (bool, episode order) of `agent` at `speed` in `per_episode` ("agent@kx" -> records, as
    `simbench.envs.bench.run_bench` returns them), None when that agent and speed did not run."""
    recs = per_episode.get(f"{agent}@{float(speed):g}x")
    return None if recs is None else np.array([e["capture"] for e in recs], bool)


def evaluate_targets(per_episode: dict[str, list[dict]], speeds: list[float]) -> list[dict[str, Any]]:
    """Each of `TARGETS` whose agents ran (`per_episode`: "agent@kx" -> records, as `run_bench` returns them):
    {"id", "statement", "met", "evidence": [...]}, the evidence per speed with its number and 95 % interval.

    * learned-vs-oracle: the learned agent with the most captures at 1× (ties: the first in
      `simbench.envs.episode.LEARNED`),
      picked on these same episodes — the question is whether any learned agent gets there — over "gt-delayed";
      met when the ratio of capture rates is ≥ 0.8.
    * chronofuse-vs-rvt: the paired difference "chronofuse" − "rvt" at every speed; met when it is ≥ 0 at every
      speed and its interval lies above 0 at the highest.
    * ego-kalman-vs-delayed: "gt-delayed-ego-kalman" − "gt-delayed" ≥ 0 at every speed.
    """
    def cap(agent, k):
        return captures(per_episode, agent, k)

    out = []
    one = next((k for k in speeds if float(k) == 1.0), None)
    oracle = None if one is None else cap("gt-delayed", one)
    learned = [] if one is None else [(a, c) for a in LEARNED if (c := cap(a, one)) is not None]
    if oracle is not None and oracle.any() and learned:
        best, c = max(learned, key=lambda ac: int(ac[1].sum()))   # max keeps the first of equal counts
        r = paired_ratio(c, oracle)
        out.append({"id": TARGETS[0][0], "statement": TARGETS[0][1], "met": r["ratio"] >= 0.8,
                    "evidence": [{"speed": 1.0, "agent": best, "reference": "gt-delayed", **r}]})
    for (tid, text), (a, b) in zip(TARGETS[1:], (("chronofuse", "rvt"), ("gt-delayed-ego-kalman", "gt-delayed"))):
        ev = [{"speed": float(k), "agent": a, "reference": b, **paired_difference(cap(a, k), cap(b, k))}
              for k in speeds if cap(a, k) is not None and cap(b, k) is not None]
        if not ev:
            continue
        met = all(e["difference"] >= 0 for e in ev)
        if tid == "chronofuse-vs-rvt":
            met = met and max(ev, key=lambda e: e["speed"])["ci95"][0] > 0
        out.append({"id": tid, "statement": text, "met": bool(met), "evidence": ev})
    return out


def format_targets(targets: list[dict[str, Any]]) -> str:
    """Markdown list of `evaluate_targets`' verdicts, one line per target and its evidence per speed."""
    lines = []
    for t in targets:
        ev = []
        for e in t["evidence"]:
            if "ratio" in e:
                ev.append(f"{e['agent']} / {e['reference']} at {e['speed']:g}x = {e['ratio']:.2f} "
                          f"[{e['ci95'][0]:.2f}, {e['ci95'][1]:.2f}]")
            else:
                ev.append(f"{e['speed']:g}x {e['difference']:+.2f} [{e['ci95'][0]:+.2f}, {e['ci95'][1]:+.2f}]")
        lines.append(f"- **{'met' if t['met'] else 'missed'}**: {t['statement']} — " + "; ".join(ev))
    return "\n".join(lines)


def summarize(eps: list[dict]) -> dict:
    """Capture rate (+ Wilson 95 %), mean time to intercept (captures only, s), median miss distance (min range,
    m), crash rate, the ground truth's median longer box side (px; median, 10th and 90th percentile over the
    episodes of the per-episode median) and the mean fraction of steps with the target in view."""
    cap = np.array([e["capture"] for e in eps], bool)
    tti = np.array([e["time_to_intercept_s"] for e in eps if e["capture"]], float)
    side = np.array([e["median_box_side_px"] for e in eps], float)
    n = len(eps)
    return {"episodes": n, "captures": int(cap.sum()), "capture_rate": float(cap.mean()) if n else None,
            "capture_ci95": list(wilson_interval(int(cap.sum()), n)),
            "mean_time_to_intercept_s": float(np.mean(tti)) if tti.size else None,
            "median_miss_distance_m": float(np.median([e["min_range_m"] for e in eps])) if n else None,
            "crash_rate": float(np.mean([e["crash"] for e in eps])) if n else None,
            "box_side_px": {"median": float(np.median(side)), "p10": float(np.percentile(side, 10)),
                            "p90": float(np.percentile(side, 90))} if n else None,
            "in_view_fraction": float(np.mean([e["in_view_fraction"] for e in eps])) if n else None}


def format_table(rows: list[dict], paired: list[dict] | None = None, targets: list[dict] | None = None) -> str:
    """Markdown tables of the rows (`format_matrix`, then one line per agent and speed; given `paired`, the paired
    differences; given `targets`, `format_targets`' verdicts)."""
    def f(v, fmt):
        return "–" if v is None else format(v, fmt)
    lines = ["Captures [Wilson 95 % interval of the capture rate]:", "", format_matrix(rows), "",
             "| agent | speed | episodes | capture rate [Wilson 95 %] | mean time to intercept (s) "
             "| median miss distance (m) | crash rate | target box side px (median; p10–p90) | in view |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["capture_ci95"]
        bs = r["box_side_px"]
        lines.append(f"| {DESCRIPTIONS[r['agent']]} | {r['speed']:g}x | {r['episodes']} | "
                     f"{f(r['capture_rate'], '.2f')} [{lo:.2f}, {hi:.2f}] | "
                     f"{f(r['mean_time_to_intercept_s'], '.2f')} | {f(r['median_miss_distance_m'], '.3f')} | "
                     f"{f(r['crash_rate'], '.2f')} | {bs['median']:.1f}; {bs['p10']:.1f}–{bs['p90']:.1f} | "
                     f"{r['in_view_fraction']:.2f} |")
    if paired:
        lines += ["", "Paired differences of capture rate (same episodes; 95 % paired-bootstrap interval; "
                  "McNemar discordant episodes):", "",
                  "| agent − reference | speed | difference [95 %] | only agent / only reference |",
                  "|---|---|---|---|"]
        for p in paired:
            lines.append(f"| {p['agent']} − {p['reference']} | {p['speed']:g}x | {p['difference']:+.2f} "
                         f"[{p['ci95'][0]:+.2f}, {p['ci95'][1]:+.2f}] | {p['only_a']} / {p['only_b']} |")
    if targets:
        lines += ["", "Targets (capture-rate differences and ratios over the same episodes, 95 % paired-bootstrap "
                  "intervals):", "", format_targets(targets)]
    return "\n".join(lines)


def format_matrix(rows: list[dict]) -> str:
    """Markdown table of capture rates [Wilson 95 %] (and crash rates), one row per agent, one column per speed."""
    speeds = sorted(dict.fromkeys(r["speed"] for r in rows))
    lines = ["| pursuer fed by | " + " | ".join(f"{k:g}×" for k in speeds) + " |", "|---|" + "---|" * len(speeds)]
    for agent in dict.fromkeys(r["agent"] for r in rows):
        cells = []
        for k in speeds:
            r = next((r for r in rows if r["agent"] == agent and r["speed"] == k), None)
            if r is None:
                cells.append("–")
                continue
            crashes = round(r["crash_rate"] * r["episodes"]) if r["crash_rate"] else 0
            cells.append(f"{r['captures']}/{r['episodes']} [{r['capture_ci95'][0]:.2f}, {r['capture_ci95'][1]:.2f}]"
                         + (f", {crashes} crashed" if crashes else ""))
        lines.append(f"| {DESCRIPTIONS[agent]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> None:
    """Capture rate (with Wilson intervals), time to intercept and miss distance against k, one line per agent
    (PNG, atomic)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 4.6))
    for agent in dict.fromkeys(r["agent"] for r in rows):
        rr = sorted((r for r in rows if r["agent"] == agent), key=lambda r: r["speed"])
        k = [r["speed"] for r in rr]
        cap = np.array([r["capture_rate"] for r in rr], float)
        err = np.array([[c - r["capture_ci95"][0], r["capture_ci95"][1] - c] for c, r in zip(cap, rr)]).T
        axes[0].errorbar(k, cap, yerr=err, fmt="o-", capsize=3, label=DESCRIPTIONS[agent])
        for ax, key in zip(axes[1:], ("mean_time_to_intercept_s", "median_miss_distance_m")):
            ax.plot(k, [np.nan if r[key] is None else r[key] for r in rr], "o-")
    for ax, t in zip(axes, ("capture rate (Wilson 95 %)", "mean time to intercept (s)", "median miss distance (m)")):
        ax.set_xlabel("speed multiplier k")
        ax.set_title(t)
        ax.grid(alpha=0.3)
    axes[2].axhline(0.2, color="k", lw=0.8, ls="--")
    axes[0].set_ylim(0, 1.05)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.035 * ((len(labels) + 1) // 2), 1, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
