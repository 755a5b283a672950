"""Study speed: the same 8-job study (the 4 sample operators × left, right arm, one α, the
dashboard's "quick" budget) serially in this process and on a local Dask cluster, in one run.

Run: python bench/bench_study.py [workers]   (default 2 worker processes)
"""

import sys
import tempfile
from pathlib import Path

from app import study, study_manifest
from app.dashboard.views import BUDGETS
from app.resources import SAMPLE_LOGS


def main() -> None:
    workers = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    quick = next(v for k, v in BUDGETS.items() if k.startswith("quick"))
    ops = [{"name": f"operator_{n}", "train": [str(SAMPLE_LOGS / f"operator_{n}" / "train")],
            "test": [str(SAMPLE_LOGS / f"operator_{n}" / "test")]} for n in "abcd"]
    manifest = study_manifest.Manifest.from_dict({"name": "bench", "arms": ["left", "right"], "alphas": [0.5],
                                         "settings": quick, "operators": ops}, Path("."))
    with tempfile.TemporaryDirectory() as tmp:
        serial = study.run_study(manifest, Path(tmp) / "serial", serial=True)
        cluster = study.run_study(manifest, Path(tmp) / "cluster", workers=workers)
    assert serial.ran == cluster.ran == 8 and serial.failed == cluster.failed == 0
    print(f"study: serial {serial.seconds:.1f} s, cluster {cluster.seconds:.1f} s, "
          f"speed-up {serial.seconds / cluster.seconds:.2f}× ({workers} workers, 8 jobs; both include the "
          "working patterns, the cluster its start-up)")
    per_job = serial.table["seconds"].mean()
    print(f"  mean job {per_job:.1f} s serially, {cluster.table['seconds'].mean():.1f} s on a worker")


if __name__ == "__main__":
    main()
