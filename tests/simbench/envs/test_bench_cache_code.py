"""The episode cache's code identity (`simbench.envs.bench.code_id`): it covers the code an episode runs and
nothing an episode does not import (`NOT_EPISODE_CODE`), so a benchmark resumes across commits that touch only the
statistics, tables, CLIs or the study, and runs the episodes again after any other change."""

from __future__ import annotations

import json
import subprocess
import sys

from simbench.envs import bench

# one oracle and one learned (untrained nano RVT) episode in a fresh interpreter that imports only the episode
# module, then the chronofuse / simbench files it loaded (relative to the packages' parent folder)
_SCRIPT = r"""
import json, sys
from pathlib import Path
from chronofuse.checkpoint import save_checkpoint
from chronofuse.models import build_model
from chronofuse.runconfig import TrainConfig
from simbench.envs.episode import BenchSettings, run_one

model = build_model(size="nano", variant="rvt", num_classes=3)
ck = save_checkpoint(Path(sys.argv[1]) / "rvt.pt", {
    "model": model.state_dict(), "train_config": TrainConfig(variant="rvt", size="nano", num_classes=3).to_dict(),
    "model_info": {"size": "nano", "variant": "rvt", "num_classes": 3}})
s = BenchSettings(width=64, height=48, duration_s=0.1)
for agent, ckpt in (("gt-delayed-ego-kalman", None), ("rvt-ego-kalman", str(ck)), ("chronofuse-ego", str(ck))):
    try:
        run_one(agent, ckpt, 1.0, 0, s)
    except Exception as exc:   # chronofuse-ego on an RVT checkpoint may refuse it; the imports are what we count
        print(type(exc).__name__, file=sys.stderr)
loaded = sorted({Path(m.__file__).as_posix() for n, m in list(sys.modules.items())
                 if n.split(".")[0] in ("chronofuse", "simbench") and getattr(m, "__file__", None)})
print(json.dumps(loaded))
"""


def test_an_episode_imports_none_of_the_code_the_cache_ignores(tmp_path):
    out = subprocess.run([sys.executable, "-c", _SCRIPT, str(tmp_path)], capture_output=True, text=True,
                         timeout=600, check=True)
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    files = set(bench.episode_code_files())
    for path in loaded:        # every loaded file is hashed by code_id (none is in NOT_EPISODE_CODE)
        assert any(path.endswith("/" + r) for r in files), f"{path}: an episode imports it, but code_id ignores it"
    assert any(p.endswith("simbench/envs/episode.py") for p in loaded)
    assert any(p.endswith("chronofuse/models/__init__.py") for p in loaded)   # the learned episode ran its model


def test_the_code_identity_follows_the_episode_code_only(tmp_path, monkeypatch):
    files = bench.episode_code_files()
    assert "simbench/envs/episode.py" in files and "simbench/envs/intercept.py" in files
    assert "chronofuse/inference.py" in files
    for ignored in ("simbench/envs/bench.py", "simbench/envs/bench_report.py", "simbench/cli/intercept_bench.py",
                    "simbench/study/runner.py", "chronofuse/train/__init__.py"):
        assert ignored not in files
    assert bench.code_id() == bench.code_id() and len(bench.code_id()) == 16
    f = tmp_path / "episode.py"
    f.write_text("A = 1\n")
    monkeypatch.setattr(bench, "episode_code_files", lambda: {"simbench/envs/episode.py": f})
    a = bench.code_id()
    f.write_text("A = 2\n")                      # an edit of episode code: another identity
    assert bench.code_id() != a
    monkeypatch.setattr(bench, "EPISODE_LIBRARIES", ("numpy",))   # another library set: another identity
    assert bench.code_id() != a
