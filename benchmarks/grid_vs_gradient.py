"""Gradient tuning vs grid search (issue 5, item 6): Madgwick's β, and the two most
influential parameters of our filter (acc_noise, mag_noise), on BROAD excerpts.

Grid: every point is one forward pass over the data (batched with vmap over the grid).
Gradient: BFGS with Armijo backtracking (acs_jax/tune/search.py) from the defaults; every
value_and_grad call counts as one evaluation (it costs about 3 forward passes: the
"forward-equivalent" column). Success: loss within 2 % of the grid optimum with at least
20x fewer evaluations.

    PYTHONPATH=. python benchmarks/grid_vs_gradient.py [--trials 3] [--samples 12000] [--json OUT]
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=3, help="number of BROAD trials (the first N by name)")
    ap.add_argument("--skip", type=int, default=9000, help="leading samples dropped from each trial")
    ap.add_argument("--samples", type=int, default=12000, help="samples kept per trial")
    ap.add_argument("--grid1", type=int, default=161, help="grid points for Madgwick's beta")
    ap.add_argument("--grid2", type=int, default=21, help="grid points per axis for the 2-D grid")
    ap.add_argument("--json", default=None, help="write results as JSON here")
    a = ap.parse_args(argv)

    from acs_jax.filter.files import load_filter
    from acs_jax.filter.params import FilterParams
    from acs_jax.io.broad import load_broad
    from acs_jax.tune.losses import LossSpec, reduce_losses, sample_loss
    from acs_jax.tune.madgwick import MadgwickParams, madgwick_run
    from acs_jax.tune.objective import dataset_loss, make_data
    from acs_jax.tune.search import grid_search, quasi_newton

    root = Path(os.environ.get("ACS_JAX_DATA", Path(__file__).resolve().parents[1] / ".." / "shared" / "data"))
    files = sorted(f for f in glob.glob(str(root / "broad" / "*")) if f.endswith((".hdf5", ".mat")))[: a.trials]
    recs = [load_broad(f).slice(a.skip, a.skip + a.samples) for f in files]
    chunk = 100
    data = make_data(recs, chunk)
    spec = LossSpec()
    rows = []

    def compare(name, loss_raw, x0, axes, max_evals):
        vg = jax.jit(jax.value_and_grad(loss_raw))
        batch = jax.jit(jax.vmap(loss_raw))
        t = time.time()
        xg, fg, ng, _ = grid_search(lambda X: np.concatenate([np.asarray(batch(jnp.asarray(X[i:i + 64], jnp.float32)))
                                                              for i in range(0, len(X), 64)]), axes)
        tg = time.time() - t

        def vgn(x):
            v, g = vg(jnp.asarray(x, jnp.float32))
            return float(v), np.atleast_1d(np.asarray(g, float))

        t = time.time()
        x, f, n, _ = quasi_newton(vgn, np.asarray(x0, float), max_evals=max_evals)
        tq = time.time() - t
        r = {"problem": name, "grid_evals": ng, "grid_loss_deg": float(np.rad2deg(fg)), "grid_x": np.exp(xg).tolist(),
             "grad_evals": n, "grad_forward_equiv": 3 * n, "grad_loss_deg": float(np.rad2deg(f)), "grad_x": np.exp(x).tolist(),
             "loss_ratio": f / fg, "evals_ratio": ng / n, "grid_s": tg, "grad_s": tq}
        rows.append(r)

    def mw_loss(raw):
        # the peer (Madgwick) through its own runner; the same loss as the tuner's (LossSums)
        p = MadgwickParams.from_raw({"beta": raw[0]})

        def sums(inp, q_ref, m):
            q = madgwick_run(p, inp, True)
            return jnp.sum(jnp.where(m, sample_loss(spec, q, q_ref), 0.0)), jnp.sum(m.astype(jnp.float32))

        s_, n_ = jax.vmap(sums)(data.inputs, data.q_ref, data.mask)
        return reduce_losses(spec, s_, n_)[0]

    compare("madgwick beta (9D)", mw_loss, [np.log(0.1)], [np.linspace(np.log(0.002), np.log(1.0), a.grid1)], 8)

    base, config = load_filter(None)  # 9D, the default schedule
    config = config.for_dt(recs[0].dt)  # a schedule set in Hz, resolved for the trials' rate

    def our_loss(raw):
        r = dict(base.raw)
        r["acc_noise"], r["mag_noise"] = raw[0], raw[1]
        return dataset_loss(FilterParams.from_raw(r), config, None, data, spec, chunk)[0]

    ax1 = np.linspace(np.log(5e-4), np.log(0.5), a.grid2)
    ax2 = np.linspace(np.log(2e-3), np.log(2.0), a.grid2)
    compare("ours acc_noise, mag_noise (9D)", our_loss,
            [float(base.raw["acc_noise"]), float(base.raw["mag_noise"])], [ax1, ax2], max(a.grid2 ** 2 // 20, 2))

    print(f"{'problem':34s} {'grid evals':>10s} {'grid loss°':>10s} {'grad evals':>10s} {'grad loss°':>10s} {'loss/grid':>9s} {'evals ×':>8s}")
    for r in rows:
        print(f"{r['problem']:34s} {r['grid_evals']:10d} {r['grid_loss_deg']:10.4f} {r['grad_evals']:10d} {r['grad_loss_deg']:10.4f} "
              f"{r['loss_ratio']:9.4f} {r['evals_ratio']:8.1f}")
        print(f"{'':34s} grid x = {np.round(r['grid_x'], 5).tolist()}  gradient x = {np.round(r['grad_x'], 5).tolist()}")
    out = {"machine": platform.platform(), "device": str(jax.devices()[0]), "date": time.strftime("%Y-%m-%d"),
           "trials": [r.name for r in recs], "samples": a.samples, "rows": rows}
    if a.json:
        from acs_jax.atomic import atomic_write

        with atomic_write(a.json) as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
