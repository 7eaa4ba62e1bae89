#!/usr/bin/env python
"""What the adaptive-sampling bound λ costs and buys (not a test; writes results/sampling/).

For every (seed, speed) of a scene, one `SequenceSource` renders the union of the adaptive render times of every λ
(each frame once) and feeds each λ's own times into its own `EventSimulator`s. The reference is λ = 0.25 px.
Compared with the reference, per λ and DVS preset:

* **count error**: (N_λ − N_ref) / N_ref of the events of the whole sequence;
* **timing error**: for each event, the nearest reference event of the same pixel and polarity (within 5 ms):
  |Δt| quantiles (µs) and the fraction of events that have such a partner, both ways (λ → ref, ref → λ);
* **histogram L1**: Σ|H_λ − H_ref| / Σ H_ref over RVT stacked histograms (2 × 10 bins, counts clipped at 10) of
  consecutive 33.33 ms windows — what the detector sees.

The **sensor-noise floor** is the same three numbers between two DVS seeds of the reference (realistic preset:
threshold mismatch, 100 µs refractory period, 200 Hz bandwidth, leak and shot noise): two recordings of the same
scene by two sensors differ by that much anyway. The cheapest λ whose realistic-preset errors stay within the floor
is the recommended default. The clean preset (deterministic, no noise) shows the sampling error alone.

    .venv/bin/python benchmarks/sampling_fidelity.py --seeds 0 1 2 --speeds 1 4 --duration 0.5 \
        --out results/sampling
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import simbench.gl  # noqa: F401  (sets the GL backend, default egl, before anything imports mujoco)
from chronofuse.io import EVENT_DTYPE
from chronofuse.representations import stacked_histogram
from chronofuse.units import DEFAULT_PERIOD_US
from simbench.events import DVSConfig, EventSimulator
from simbench.sequence import SequenceSource

REF = 0.25
WIN_US = DEFAULT_PERIOD_US
MATCH_US = 5_000


def run_case(scene: str, seed: int, speed: float, lambdas: list[float], duration_us: int, width: int,
             height: int) -> dict:
    """Events per (λ, stream) for one sequence; streams: clean, realistic (seed A) and, for the reference,
    realistic with a second DVS seed (B)."""
    src = SequenceSource(scene, seed=seed, speed=speed, width=width, height=height, duration_us=duration_us)
    try:
        times = {lam: np.fromiter(src.sample_times(lambda_px=lam), dtype=np.int64) for lam in lambdas}
        forced = {}
        for lam in lambdas:  # sampling_stats of the last run only: recompute per λ for the forced count
            list(src.sample_times(lambda_px=lam))
            forced[lam] = int(src.sampling_stats["forced_by_max_hz"])
        union = np.unique(np.concatenate(list(times.values())))
        members = {lam: set(times[lam].tolist()) for lam in lambdas}
        sims = {}
        for lam in lambdas:
            sims[(lam, "clean")] = EventSimulator(height, width, DVSConfig.clean(), seed=1)
            sims[(lam, "realistic")] = EventSimulator(height, width, DVSConfig.realistic(), seed=1)
        sims[(REF, "realistic_B")] = EventSimulator(height, width, DVSConfig.realistic(), seed=2)
        out: dict = {k: [] for k in sims}
        c0 = time.process_time()
        for t in union.tolist():
            lum = src.render(int(t)).luminance
            for (lam, kind), sim in sims.items():
                if t in members[lam]:
                    ev = sim.feed(lum, int(t))
                    if ev.size:
                        out[(lam, kind)].append(ev)
        cpu = time.process_time() - c0
    finally:
        src.close()
    events = {k: (np.concatenate(v) if v else np.zeros(0, EVENT_DTYPE)) for k, v in out.items()}
    return {"events": events, "renders": {lam: int(len(times[lam]) - 1) for lam in lambdas},
            "forced_by_max_hz": forced, "union_renders": int(len(union)), "cpu_s": cpu}


def _nearest_dt(a: np.ndarray, b: np.ndarray, width: int) -> np.ndarray:
    """|Δt| (µs) from each event of `a` to the nearest event of `b` with the same pixel and polarity (inf: none)."""
    if a.size == 0:
        return np.zeros(0)
    if b.size == 0:
        return np.full(a.size, np.inf)
    big = np.int64(1) << 34
    ka = ((a["y"].astype(np.int64) * width + a["x"]) * 2 + a["p"]) * big + a["t"]
    kb = np.sort(((b["y"].astype(np.int64) * width + b["x"]) * 2 + b["p"]) * big + b["t"])
    j = np.searchsorted(kb, ka)
    best = np.full(a.size, np.inf)
    for jj in (j - 1, j):
        ok = (jj >= 0) & (jj < kb.size)
        cand = kb[np.clip(jj, 0, kb.size - 1)]
        same = ok & (cand // big == ka // big)
        d = np.abs(cand - ka).astype(np.float64)
        best = np.where(same & (d < best), d, best)
    return best


def _hist_l1(a: np.ndarray, b: np.ndarray, duration_us: int, width: int, height: int) -> tuple[float, float]:
    """(Σ|H_a − H_b|, Σ H_b) over consecutive stacked-histogram windows."""
    num = den = 0.0
    ta, tb = a["t"], b["t"]
    for t1 in range(WIN_US, duration_us + 1, WIN_US):
        t0 = t1 - WIN_US
        wa = a[np.searchsorted(ta, t0, "right"):np.searchsorted(ta, t1, "right")]
        wb = b[np.searchsorted(tb, t0, "right"):np.searchsorted(tb, t1, "right")]
        ha = stacked_histogram(wa, height, width).astype(np.int32)
        hb = stacked_histogram(wb, height, width).astype(np.int32)
        num += float(np.abs(ha - hb).sum())
        den += float(hb.sum())
    return num, den


def compare(a: np.ndarray, ref: np.ndarray, duration_us: int, width: int, height: int) -> dict:
    d_ab = _nearest_dt(a, ref, width)
    d_ba = _nearest_dt(ref, a, width)
    num, den = _hist_l1(a, ref, duration_us, width, height)
    m = d_ab[d_ab <= MATCH_US]
    return {"n": int(a.size), "n_ref": int(ref.size),
            "dt_matched": m, "matched_frac": float(m.size / max(a.size, 1)),
            "ref_matched_frac": float(np.count_nonzero(d_ba <= MATCH_US) / max(ref.size, 1)),
            "hist_num": num, "hist_den": den}


def summarise(parts: list[dict]) -> dict:
    n = sum(p["n"] for p in parts)
    n_ref = sum(p["n_ref"] for p in parts)
    dt = np.concatenate([p["dt_matched"] for p in parts]) if parts else np.zeros(0)
    q = (lambda x: float(np.quantile(dt, x)) if dt.size else float("nan"))  # noqa: E731
    per_seq = [abs(p["n"] - p["n_ref"]) / max(p["n_ref"], 1) for p in parts]
    return {"events": n, "events_ref": n_ref, "count_err": (n - n_ref) / max(n_ref, 1),
            "count_err_abs_mean_per_seq": float(np.mean(per_seq)) if per_seq else float("nan"),
            "dt_median_us": q(0.5), "dt_p90_us": q(0.9), "dt_p99_us": q(0.99),
            "matched_frac": float(np.average([p["matched_frac"] for p in parts],
                                             weights=[max(p["n"], 1) for p in parts])),
            "ref_matched_frac": float(np.average([p["ref_matched_frac"] for p in parts],
                                                 weights=[max(p["n_ref"], 1) for p in parts])),
            "hist_l1": sum(p["hist_num"] for p in parts) / max(sum(p["hist_den"] for p in parts), 1.0)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="mixed")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0, 4.0])
    ap.add_argument("--lambdas", type=float, nargs="+", default=[0.5, 1.0, 2.0, 4.0])
    ap.add_argument("--duration", type=float, default=0.5, help="simulated seconds per sequence")
    ap.add_argument("--resolution", default="320x240")
    ap.add_argument("--out", default="results/sampling")
    ap.add_argument("--from-json", default=None, help="only rewrite table and plot from a fidelity.json")
    a = ap.parse_args(argv)
    if a.from_json:
        res = json.loads(Path(a.from_json).read_text())
        res["recommendation"] = recommend(res)
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "fidelity.json").write_text(json.dumps(res, indent=2) + "\n")
        (out / "fidelity.md").write_text(table(res))
        plot(res, out / "fidelity.png")
        print(table(res))
        return 0
    w, h = (int(v) for v in a.resolution.lower().split("x"))
    dur = int(round(a.duration * 1e6))
    lambdas = [REF] + sorted(set(a.lambdas) - {REF})
    load0 = os.getloadavg()
    rows: dict = {}
    renders: dict = {}
    cpu = 0.0
    for speed in a.speeds:
        acc = {(lam, kind): [] for lam in lambdas for kind in ("clean", "realistic")}
        acc[("noise", "realistic")] = []
        nren = {lam: 0 for lam in lambdas}
        for seed in a.seeds:
            r = run_case(a.scene, seed, speed, lambdas, dur, w, h)
            cpu += r["cpu_s"]
            ev = r["events"]
            for lam in lambdas:
                nren[lam] += r["renders"][lam]
                for kind in ("clean", "realistic"):
                    acc[(lam, kind)].append(compare(ev[(lam, kind)], ev[(REF, kind)], dur, w, h))
            acc[("noise", "realistic")].append(compare(ev[(REF, "realistic_B")], ev[(REF, "realistic")], dur, w, h))
            print(f"# speed {speed:g} seed {seed}: renders {r['renders']} forced {r['forced_by_max_hz']} "
                  f"cpu {r['cpu_s']:.0f} s", file=sys.stderr, flush=True)
        sim_s = a.duration * len(a.seeds)
        renders[f"{speed:g}"] = {f"{lam:g}": nren[lam] / sim_s for lam in lambdas}
        rows[f"{speed:g}"] = {f"{k[0]}|{k[1]}": summarise(v) for k, v in acc.items()}
    res = {"config": {"scene": a.scene, "seeds": a.seeds, "speeds": a.speeds, "lambdas": lambdas, "reference": REF,
                      "duration_s": a.duration, "resolution": a.resolution, "window_us": WIN_US,
                      "match_us": MATCH_US},
           "host": {"cpus": os.cpu_count(), "python": platform.python_version(), "load_avg_start": load0,
                    "load_avg_end": os.getloadavg()},
           "render_cpu_s": round(cpu, 1), "renders_per_sim_s": renders, "rows": rows}
    res["recommendation"] = recommend(res)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "fidelity.json").write_text(json.dumps(res, indent=2) + "\n")
    (out / "fidelity.md").write_text(table(res))
    plot(res, out / "fidelity.png")
    print(table(res))
    return 0


def recommend(res: dict) -> dict:
    """Per speed, the largest λ (all smaller ones passing too) whose realistic-preset errors are within the
    sensor-noise floor (two DVS seeds of the reference): ``strict`` — count error (all sequences, or the
    per-sequence mean), timing-error P90 and histogram L1; ``timing_l1`` — the last two only (see
    results/sampling/README.md for why the count is the weakest test here)."""
    out: dict = {"strict": {}, "timing_l1": {}}
    for sp, rows in res["rows"].items():
        floor = rows["noise|realistic"]
        for rule in out:
            best = REF
            for lam in res["config"]["lambdas"]:
                r = rows[f"{lam}|realistic"]
                count_ok = (abs(r["count_err"]) <= abs(floor["count_err"]) + 1e-12 or
                            r["count_err_abs_mean_per_seq"] <= floor["count_err_abs_mean_per_seq"])
                ok = r["dt_p90_us"] <= floor["dt_p90_us"] and r["hist_l1"] <= floor["hist_l1"]
                if ok and (count_ok or rule == "timing_l1"):
                    best = lam
                else:
                    break
            out[rule][sp] = best
    for rule in ("strict", "timing_l1"):
        out[rule]["all speeds"] = min(out[rule].values()) if out[rule] else REF
    return out


def table(res: dict) -> str:
    c = res["config"]
    lines = [f"# Adaptive sampling fidelity: scene {c['scene']}, {c['resolution']}, seeds {c['seeds']}, "
             f"{c['duration_s']} s each, reference λ = {c['reference']} px",
             "",
             f"Load average at start {res['host']['load_avg_start'][0]:.1f}, end {res['host']['load_avg_end'][0]:.1f} "
             f"({res['host']['cpus']} CPUs). Count error: (N − N_ref)/N_ref (all sequences; per-sequence mean of "
             f"|·| in brackets). |Δt|: nearest same-pixel same-polarity reference event within {c['match_us']} µs "
             f"(median / P90 / P99), matched: fraction of events with such a partner (λ→ref / ref→λ). "
             f"Hist L1: Σ|H − H_ref| / Σ H_ref of 33.33 ms stacked histograms. *noise floor*: realistic preset, "
             f"DVS seed 2 vs seed 1 on the reference frames.",
             "",
             "| speed | λ (px) | renders / sim s | preset | count err | |Δt| med / P90 / P99 (µs) | matched | "
             "hist L1 |",
             "|---:|---:|---:|---|---:|---:|---:|---:|"]
    for sp, rows in res["rows"].items():
        rps = res["renders_per_sim_s"][sp]
        for kind in ("realistic", "clean"):
            for lam in c["lambdas"]:
                r = rows[f"{lam}|{kind}"]
                ref = " (ref)" if lam == c["reference"] else ""
                lines.append(f"| {sp} | {lam:g}{ref} | {rps[f'{lam:g}']:.0f} | {kind} | {100 * r['count_err']:+.2f} % "
                             f"({100 * r['count_err_abs_mean_per_seq']:.2f} %) | {r['dt_median_us']:.0f} / "
                             f"{r['dt_p90_us']:.0f} / {r['dt_p99_us']:.0f} | {100 * r['matched_frac']:.1f} / "
                             f"{100 * r['ref_matched_frac']:.1f} % | {r['hist_l1']:.3f} |")
            if kind == "realistic":
                r = rows["noise|realistic"]
                lines.append(f"| {sp} | *noise floor* | – | realistic, seed 2 vs 1 | {100 * r['count_err']:+.2f} % "
                             f"({100 * r['count_err_abs_mean_per_seq']:.2f} %) | {r['dt_median_us']:.0f} / "
                             f"{r['dt_p90_us']:.0f} / {r['dt_p99_us']:.0f} | {100 * r['matched_frac']:.1f} / "
                             f"{100 * r['ref_matched_frac']:.1f} % | {r['hist_l1']:.3f} |")
    rec = res["recommendation"]
    for rule, text in (("strict", "count, timing P90 and histogram L1"), ("timing_l1", "timing P90 and histogram L1")):
        lines += ["", f"Largest λ within the noise floor ({text}, realistic preset): " +
                  ", ".join(f"{k}× → {v:g} px" for k, v in rec[rule].items() if k != "all speeds") +
                  f"; all speeds {rec[rule]['all speeds']:g} px."]
    lines.append("")
    return "\n".join(lines)


def plot(res: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    c = res["config"]
    lams = [lam for lam in c["lambdas"] if lam != c["reference"]]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    metrics = [("count_err_abs_mean_per_seq", "|count error| per sequence", 100, "%"),
               ("dt_p90_us", "timing error P90", 1, "µs"), ("hist_l1", "stacked-histogram L1", 1, ""),
               (None, "renders per simulated s", 1, "")]
    for ax, (key, title, scale, unit) in zip(axes, metrics):
        for sp, rows in res["rows"].items():
            if key is None:
                ax.plot(c["lambdas"], [res["renders_per_sim_s"][sp][f"{lam:g}"] for lam in c["lambdas"]], "o-",
                        label=f"{sp}×")
                continue
            for kind, style in (("realistic", "o-"), ("clean", "s--")):
                ax.plot(lams, [scale * rows[f"{lam}|{kind}"][key] for lam in lams], style, label=f"{sp}× {kind}")
            ax.axhline(scale * rows["noise|realistic"][key], ls=":", color=ax.lines[-2].get_color(),
                       label=f"{sp}× noise floor")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("λ (px)")
        ax.set_title(title + (f" ({unit})" if unit else ""))
        if key is None:
            ax.set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Adaptive sampling vs reference λ = {c['reference']} px ({c['scene']}, {c['resolution']})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
