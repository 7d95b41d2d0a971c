"""C vs JAX on every real recording present: max angle (deg) over every sample.

Run: ``PYTHONPATH=. python benchmarks/firmware_equivalence.py [--json OUT]``. Uses
``filter.run`` (chunked, jit, CPU) as the JAX reference and the host build of the exported
C (``-ffp-contract=off``) with default parameters and ``FilterConfig()`` (correct_every 12),
9-axis and 6-axis.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from acs_jax.io import load_recording as load_any  # noqa: E402
from acs_jax.export.host import host_filter  # noqa: E402
from acs_jax.filter import FilterConfig, FilterParams, run, to_inputs  # noqa: E402
from tests.conftest import data_root  # noqa: E402
from tests.firmware_helpers import angle_deg  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    root = data_root()
    files = sorted((root / "broad").glob("*.hdf5")) + sorted((root / "broad").glob("*.mat"))
    files += [root / "fusion_xio" / "sensor_data.csv"]
    p = FilterParams.default()
    cf = {m: host_filter(p, use_mag=m) for m in (True, False)}
    res = {}
    for f in files:
        if not f.exists():
            continue
        rec = load_any(f)
        inp = to_inputs(rec)
        arr = [np.asarray(getattr(inp, k)) for k in ("gyr", "acc", "mag", "temp", "dt")]
        row = {"n": rec.n}
        for m in (True, False):
            qj = np.asarray(run(p, FilterConfig(use_mag=m), inp).q)
            cf[m].reset()
            qc, _ = cf[m].run(*arr)
            e = angle_deg(qc, qj)
            row["9d" if m else "6d"] = {"max_deg": float(e.max()), "bit_equal_frac": float(np.mean(np.all(qc == qj, axis=1)))}
        res[f.name] = row
        print(f"{f.name:48s} n={rec.n:7d}  9D max {row['9d']['max_deg']:.2e} deg  6D max {row['6d']['max_deg']:.2e} deg")
    worst = max(max(r["9d"]["max_deg"], r["6d"]["max_deg"]) for r in res.values())
    print(f"worst over {len(res)} recordings: {worst:.2e} deg")
    if args.json:
        from acs_jax.atomic import atomic_write

        with atomic_write(args.json) as fh:
            json.dump({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "worst_deg": worst, "recordings": res}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
