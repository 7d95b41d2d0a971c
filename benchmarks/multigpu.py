"""Scaling of the batched filter and the sweep over 1, 2, 4 … all local devices.

For each device count n (sub-meshes of the first n devices, ``acs_jax.batch.batch_mesh``):

* kernel samples/s with the parameter-set axis sharded over the n devices at a fixed
  total batch (strong scaling) — ``--sets`` sets × 21 synthetic recordings;
* the sweep time of ``--sweep-sets`` parameter sets × the 21 BROAD trials (synthetic
  stand-ins of BROAD length if the data is absent);
* scaling efficiency ``(rate_n / n) / rate_1``;
* a check that the sharded sweep's per-pair RMSE equal the single-device ones
  (max |Δ| and whether bitwise equal).

Usage: ``python benchmarks/multigpu.py [--sets 48000] [--sweep-sets 10000] --json OUT``;
on a CPU it can be tried with ``XLA_FLAGS=--xla_force_host_platform_device_count=4``.
If ``jax.distributed`` cluster variables are set, all hosts' devices are used.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", type=int, default=48000, help="parameter sets of the kernel timing (× 21 recordings)")
    ap.add_argument("--sweep-sets", type=int, default=10000, help="parameter sets of the BROAD sweep")
    ap.add_argument("--chunk", type=int, default=256, help="time steps per device call")
    ap.add_argument("--unroll", type=int, default=1, help="lax.scan unroll of the kernel timing")
    ap.add_argument("--max-len", type=int, default=None, help="truncate the trials to this many samples (quick trials)")
    ap.add_argument("--json", required=True, metavar="OUT")
    args = ap.parse_args()

    from _common import broad_files, machine, print_table, synthetic_chunk, timed

    import jax
    import numpy as np

    from acs_jax.batch import batch_mesh, init_distributed, make_batch, shard
    from acs_jax.batch.kernel import chunk_metric, clock_array
    from acs_jax.batch.sweep import grid_params, sweep
    from acs_jax.filter import FilterConfig, FilterParams

    config = FilterConfig()

    init_distributed()
    devs = jax.devices()
    counts = sorted({1, *[2 ** k for k in range(1, 8) if 2 ** k <= len(devs)], len(devs)})
    res = {"machine": machine(), "devices": [str(d) for d in devs], "n_devices": len(devs),
           "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "command": " ".join(["python"] + sys.argv)}

    files = broad_files()
    if files:
        from acs_jax.io.broad import load_broad

        recs = [load_broad(f) for f in files]
    else:
        from acs_jax.recording import Recording

        rng = np.random.default_rng(0)
        recs = [Recording(t=np.arange(n) / 286.0, gyr=rng.normal(0, 0.3, (n, 3)), acc=rng.normal(0, 0.3, (n, 3)) + [0, 0, 9.81],
                          mag=rng.normal(0, 1, (n, 3)) + [0, 20, -40], quat_ref=np.tile([1.0, 0, 0, 0], (n, 1)), name=f"s{i}")
                for i, n in enumerate(np.linspace(46000, 61000, 21).astype(int))]
    if args.max_len:
        recs = [r.slice(0, args.max_len) for r in recs]
    batch = make_batch(recs)
    p = FilterParams.default()
    grid, _ = grid_params(p, {"acc_noise": np.geomspace(0.005, 0.5, args.sweep_sets)})

    rows, ref_rmse = [], None
    for n in counts:
        mesh = batch_mesh(devs[:n])
        params, state, inp, ref = synthetic_chunk(args.sets, 21, args.chunk)
        params = jax.tree.map(lambda a: shard.put(np.asarray(a), mesh, 0), shard_pad(params, n, np, jax))
        state = jax.tree.map(lambda a: shard.put(np.asarray(a), mesh, 0), shard_pad(state, n, np, jax))
        inp = jax.tree.map(lambda a: shard.put(np.asarray(a), mesh, None), inp)
        ref = jax.tree.map(lambda a: shard.put(np.asarray(a), mesh, None), ref)
        box = [state, args.chunk]
        box[0], s = chunk_metric(params, config, box[0], inp, ref, unroll=args.unroll)  # aligns every pair
        s.n.block_until_ready()
        # the kernel real runs switch to: no alignment branch, the shared correction clock for all pairs
        box[0], s = chunk_metric(params, config, box[0], inp, ref, unroll=args.unroll, aligned=True,
                                 clock=clock_array(config, box[1]))
        box[1] += args.chunk
        s.n.block_until_ready()

        def go():
            st, t_ = box
            for _ in range(4):
                st, sums = chunk_metric(params, config, st, inp, ref, unroll=args.unroll, aligned=True,
                                        clock=clock_array(config, t_))
                t_ += args.chunk
            sums.n.block_until_ready()
            box[:] = [st, t_]

        t = timed(go, repeat=2)
        rate = args.sets * 21 * args.chunk * 4 / t

        def run_sweep():
            return sweep(grid, config, batch, max_pairs=1 << 30, chunk=args.chunk, mesh=mesh if n > 1 else None, progress=False)

        t0 = time.perf_counter()
        r = run_sweep()
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = run_sweep()
        ts = time.perf_counter() - t0
        if ref_rmse is None:
            ref_rmse = r.rmse
        diff = float(np.nanmax(np.abs(r.rmse - ref_rmse)))
        rows.append({"devices": n, "kernel_samples_per_s": rate, "sweep_s": ts, "sweep_first_call_s": first,
                     "sweep_samples_per_s": batch.n_samples * args.sweep_sets / ts,
                     "max_abs_diff_deg_vs_1": diff, "bitwise_equal_vs_1": bool(np.array_equal(r.rmse, ref_rmse))})
        print(f"  {n} device(s): kernel {rate:.3g} samples/s, sweep {ts:.2f} s, |Δ| {diff:.2g}°", file=sys.stderr)
    for row in rows:
        row["kernel_efficiency"] = row["kernel_samples_per_s"] / row["devices"] / rows[0]["kernel_samples_per_s"]
        row["sweep_efficiency"] = rows[0]["sweep_s"] / row["sweep_s"] / row["devices"]
    res.update({"sets": args.sets, "sweep_sets": args.sweep_sets, "trials": batch.R, "samples_per_set": batch.n_samples,
                "rows": rows})
    print_table(rows, ["devices", "kernel_samples_per_s", "kernel_efficiency", "sweep_s", "sweep_efficiency",
                       "max_abs_diff_deg_vs_1", "bitwise_equal_vs_1"])
    from acs_jax.atomic import atomic_write

    with atomic_write(args.json) as f:
        json.dump(res, f, indent=1)
    return 0


def shard_pad(tree, n, np, jax):
    """Pad the leading (parameter-set) axis to a multiple of n."""
    from acs_jax.batch.shard import pad_axis

    return jax.tree.map(lambda a: pad_axis(np.asarray(a), 0, n), tree)


if __name__ == "__main__":
    raise SystemExit(main())
