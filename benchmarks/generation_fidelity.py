#!/usr/bin/env python
"""Generator generation 2 vs generation 1: what the cheaper frames and the speed-scaled λ change in the events
(not a test; writes results/generation/).

For every (scene, seed, speed) both generators render the same sequence (same scene, layout and motion) at their
own adaptive render times — generation 1 (``--baseline-ref``, exported with ``git archive``) at λ = 1 px, generation
2 at its λ(k) = min(k, 4) px and, for k > 1, also at λ = 1 px (``v2 λ=1``, the geometry change alone) — and feed
the frames to DVS simulators (realistic preset, DVS seed 1; clean preset). Each case runs in its own subprocess
(``PYTHONPATH`` = this checkout or the export). Metrics of generation 2 against generation 1, as in
``benchmarks/sampling_fidelity.py``: count error, |Δt| to the nearest event of the same pixel and polarity (P90),
and the L1 distance of RVT stacked histograms of 33.33 ms windows. The **noise floor** is generation 1 against
itself with DVS seed 2: two sensors recording the same scene differ by that much anyway.

    python benchmarks/generation_fidelity.py --baseline-ref main --seeds 0 1 2 --speeds 1 4 --duration 0.5 \\
        --out results/generation
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import simbench.gl  # noqa: F401  (sets the GL backend, default egl, before anything imports mujoco)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sampling_fidelity import compare, summarise

SCENES = {"mixed": (320, 240), "study": (192, 128)}


def _worker(case: dict) -> dict:
    """Render one sequence with the generator on PYTHONPATH and simulate its events; save them to case['npz']."""
    from simbench.events import DVSConfig, EventSimulator
    from simbench.sequence import SequenceSource
    w, h = SCENES[case["scene"]]
    out: dict = {}
    c0 = time.process_time()
    with SequenceSource(case["scene"], seed=case["seed"], speed=case["speed"], width=w, height=h,
                        duration_us=case["duration_us"]) as src:
        for tag, lam in case["lambdas"].items():
            times = np.fromiter(src.sample_times(lambda_px=lam), dtype=np.int64)
            if hasattr(src, "prefetch"):
                src.prefetch(times)
            sims = {"realistic": EventSimulator(h, w, DVSConfig.realistic(), seed=1),
                    "clean": EventSimulator(h, w, DVSConfig.clean(), seed=1)}
            if case["floor"]:
                sims["realistic_B"] = EventSimulator(h, w, DVSConfig.realistic(), seed=2)
            ev = {k: [] for k in sims}
            for t in times.tolist():
                lum = src.render(int(t)).luminance
                for k, sim in sims.items():
                    e = sim.feed(lum, int(t))
                    if e.size:
                        ev[k].append(e[e["t"] < case["duration_us"]])
            for k, v in ev.items():
                out[f"{tag}|{k}"] = np.concatenate(v) if v else np.zeros(0, sims[k].feed(lum, int(t) + 1).dtype)
            out[f"{tag}|renders"] = np.array([len(times) - 1])
    np.savez(case["npz"], **out)
    return {"cpu_s": time.process_time() - c0}


def run(a) -> dict:
    from baseline import exported_ref
    here = str(Path(__file__).resolve().parents[1])
    res: dict = {"config": {"baseline_ref": a.baseline_ref, "seeds": a.seeds, "speeds": a.speeds,
                            "duration_s": a.duration, "scenes": {k: f"{w}x{h}" for k, (w, h) in SCENES.items()}},
                 "host": {"cpus": os.cpu_count(), "python": platform.python_version(),
                          "load_avg_1m_start": os.getloadavg()[0]}, "rows": []}
    with exported_ref(a.baseline_ref) as (root, commit), tempfile.TemporaryDirectory() as tmp:
        res["config"]["baseline_commit"] = commit
        for scene in SCENES:
            for k in a.speeds:
                parts: dict = {}
                renders: dict = {}
                for seed in a.seeds:
                    base = {"scene": scene, "seed": seed, "speed": k, "duration_us": int(a.duration * 1e6)}
                    npz = {}
                    for gen, path, lambdas in (("v1", str(root), {"v1": 1.0}),
                                               ("v2", here, {"v2": min(k, 4.0), **({"v2 λ=1": 1.0} if k > 1 else {})})):
                        npz[gen] = str(Path(tmp) / f"{gen}-{scene}-{seed}-{k}.npz")
                        case = {**base, "lambdas": lambdas, "floor": gen == "v1", "npz": npz[gen]}
                        env = dict(os.environ, PYTHONPATH=path, OMP_NUM_THREADS="1")
                        subprocess.run([sys.executable, __file__, "--worker", json.dumps(case)], env=env, check=True,
                                       capture_output=True, text=True)
                    ev = {**dict(np.load(npz["v1"])), **dict(np.load(npz["v2"]))}
                    w, h = SCENES[scene]
                    D = base["duration_us"]
                    ref_r, ref_c = ev["v1|realistic"], ev["v1|clean"]
                    pairs = {"noise floor (v1, DVS seed 2)": (ev["v1|realistic_B"], ref_r)}
                    for tag in ("v2", "v2 λ=1"):
                        if f"{tag}|realistic" in ev:
                            pairs[tag] = (ev[f"{tag}|realistic"], ref_r)
                            pairs[f"{tag} clean"] = (ev[f"{tag}|clean"], ref_c)
                    for name, (x, y) in pairs.items():
                        parts.setdefault(name, []).append(compare(x, y, D, w, h))
                    for tag in ("v1", "v2", "v2 λ=1"):
                        if f"{tag}|renders" in ev:
                            renders.setdefault(tag, []).append(int(ev[f"{tag}|renders"][0]))
                    print(f"# {scene} {k:g}x seed {seed} done (load {os.getloadavg()[0]:.1f})", file=sys.stderr,
                          flush=True)
                for name, p in parts.items():
                    row = {"scene": scene, "speed": k, "stream": name, **summarise(p)}
                    tag = name.replace(" clean", "")
                    if tag in renders:
                        row["renders_per_sim_s"] = sum(renders[tag]) / (len(a.seeds) * a.duration)
                    row["renders_v1_per_sim_s"] = sum(renders["v1"]) / (len(a.seeds) * a.duration)
                    res["rows"].append(row)
    res["host"]["load_avg_1m_end"] = os.getloadavg()[0]
    return res


def table(res: dict) -> str:
    lines = ["| scene | speed | stream | renders / sim s (v1) | count err | |Δt| P90 (µs) | matched | hist L1 |",
             "|---|---:|---|---:|---:|---:|---:|---:|"]
    for r in res["rows"]:
        rend = f"{r['renders_per_sim_s']:.0f}" if "renders_per_sim_s" in r else "–"
        lines.append(f"| {r['scene']} | {r['speed']:g}× | {r['stream']} | {rend} ({r['renders_v1_per_sim_s']:.0f}) | "
                     f"{100 * r['count_err']:+.2f} % ({100 * r['count_err_abs_mean_per_seq']:.2f} %) | "
                     f"{r['dt_p90_us']:.0f} | {r['matched_frac']:.3f} | {r['hist_l1']:.3f} |")
    return "\n".join(lines)


def plot(res: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [r for r in res["rows"] if "clean" not in r["stream"]]
    keys = sorted({(r["scene"], r["speed"]) for r in rows})
    streams = ["noise floor (v1, DVS seed 2)", "v2", "v2 λ=1"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, field, label in ((axes[0], "dt_p90_us", "|Δt| P90 to v1 (µs)"), (axes[1], "hist_l1", "histogram L1 vs v1")):
        for j, s in enumerate(streams):
            xs, ys = [], []
            for i, key in enumerate(keys):
                for r in rows:
                    if (r["scene"], r["speed"]) == key and r["stream"] == s:
                        xs.append(i + 0.27 * (j - 1))
                        ys.append(r[field])
            ax.bar(xs, ys, width=0.25, label=s)
        ax.set_xticks(range(len(keys)), [f"{sc} {k:g}×" for sc, k in keys])
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    fig.suptitle("generation 2 vs generation 1 events (realistic DVS), against the sensor-noise floor")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    if argv is None and len(sys.argv) == 3 and sys.argv[1] == "--worker":
        print(json.dumps(_worker(json.loads(sys.argv[2]))))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", default="main", help="git revision of generation 1 (default: main)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0, 4.0])
    ap.add_argument("--duration", type=float, default=0.5, help="simulated s per sequence")
    ap.add_argument("--out", default="results/generation")
    a = ap.parse_args(argv)
    res = run(a)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "fidelity.json").write_text(json.dumps(res, indent=2) + "\n")
    md = table(res)
    (out / "fidelity.md").write_text(md + "\n")
    plot(res, out / "fidelity.png")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
