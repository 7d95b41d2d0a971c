"""Throughput of the batched filter (``acs_jax.batch``) against VQF's C++ and Fusion's C.

Measures, on one device (CPU or GPU):

* the chunk kernel (filter + BROAD metric reduced in the scan) over P parameter sets ×
  R recordings × T samples, device-resident synthetic inputs: samples/s vs batch size
  B = P·R, chunk length, ``unroll`` and T (number of chunks streamed);
* the filter alone (``chunk_quat``: every attitude written, no metric — the same work VQF's
  ``updateBatch`` does) at its best configuration (CPU: each of the kernel's configurations;
  GPU: the kernel's best);

(both kernels are ``jax.vmap`` over parameter sets and recordings of the one scan driver,
``acs_jax.filter.scan.scan``, with the ``MetricSums`` / ``Quaternions`` reducers; after the
first chunk every lane is aligned and the kernels get the shared correction clock, as
``run_grid`` does);
* the 21 BROAD trials end to end (host batch → device chunks → metric), P = 1;
* a sweep (``--sweep-sets`` parameter sets × the BROAD trials);
* peak memory (device memory stats on GPU, process RSS on CPU);
* the memory-bandwidth floor: device bandwidth (``y = x + 1`` over a large array) over
  the bytes moved per sample — inputs + reference (62 B) and, if the carried state makes
  one round trip through memory per step (as an XLA while loop does), 2 × state bytes;
* peers on the same machine, single thread: VQF C++ (``vqf.VQF.updateBatch``, 9D), x-io
  Fusion C (``imufusion.Ahrs.update`` per sample: this package has no batch call, so the
  figure includes Python call overhead and is a lower bound of the C core's speed) and a
  naive batched JAX quaternion filter (Mahony-type, gyro + accelerometer).

Usage: ``python benchmarks/throughput.py [--device cpu|gpu] [--quick] [--sweep-sets N]
[--cpu-devices N] --json OUT``. ``--quick`` finishes in about a minute on 2 cores.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time


QUICK_LEN = 12000


def parse():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", choices=("cpu", "gpu"), default=None, help="platform (default: JAX's default)")
    ap.add_argument("--quick", action="store_true", help="small configuration set (< 1 min on 2 CPU cores)")
    ap.add_argument("--sweep-sets", type=int, default=None, help="parameter sets of the sweep timing (default: 10000 on GPU, 8 on CPU, 4 quick)")
    ap.add_argument("--cpu-devices", type=int, default=None,
                    help="split the CPU into N XLA devices and shard the batch over them (uses N cores; default 1)")
    ap.add_argument("--default-xla", action="store_true",
                    help="CPU: leave XLA's default code generator (no acs_jax.batch.cpu flags) for comparison")
    ap.add_argument("--json", required=True, metavar="OUT", help="write the results here")
    return ap.parse_args()


def main() -> int:
    args = parse()
    if args.device == "cpu":
        os.environ["JAX_PLATFORMS"] = "cpu"
    xla_added = []
    if args.device != "gpu" and not args.default_xla:
        from acs_jax.batch.cpu import apply_cpu_batch_flags

        xla_added = apply_cpu_batch_flags(args.cpu_devices)
    elif args.cpu_devices:
        os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={args.cpu_devices}"
    from _common import (INPUT_BYTES, REF_BYTES, bandwidth, broad_files, machine, peak_memory, print_table,
                         state_bytes_per_pair, synthetic_chunk, timed)

    import jax
    import numpy as np

    from acs_jax.batch import batch_mesh, make_batch, run_grid
    from acs_jax.batch.kernel import chunk_metric, chunk_quat, clock_array, settled
    from acs_jax.batch.sweep import grid_params, sweep
    from acs_jax.filter import FilterConfig, FilterParams

    config = FilterConfig()  # the default schedule: corrections every 12th sample

    dev = jax.devices()[0]
    gpu = dev.platform == "gpu"
    mesh = batch_mesh() if jax.device_count() > 1 else None
    q = args.quick
    t_start = time.perf_counter()
    res: dict = {"machine": machine(), "device": str(dev), "platform": dev.platform, "n_devices": jax.device_count(),
                 "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                 "command": " ".join(["python"] + sys.argv), "quick": q,
                 "xla_flags": os.environ.get("XLA_FLAGS", ""), "xla_flags_added": xla_added}

    # ---- bandwidth -------------------------------------------------------------------
    bw = bandwidth(dev, (1 << 30) if gpu else (1 << 27 if q else 1 << 28))
    sb = state_bytes_per_pair()
    res["bandwidth_bytes_per_s"] = bw
    res["state_bytes_per_pair"] = sb
    print(f"device {dev} bandwidth {bw / 1e9:.1f} GB/s; state {sb} B/pair", file=sys.stderr)

    # ---- kernel: samples/s vs B, chunk, unroll, T --------------------------------------
    if gpu:
        configs = [(1, 21, 1024, 1), (48, 21, 1024, 1), (480, 21, 1024, 1), (4800, 21, 1024, 1), (4800, 21, 1024, 4),
                   (48000, 21, 256, 1), (48000, 21, 256, 4)] if not q else [(480, 21, 1024, 1), (48000, 21, 256, 1)]
        n_chunks = (1, 16)
    else:
        configs = [(1, 21, 1024, 1), (16, 21, 1024, 1), (64, 21, 1024, 1), (256, 21, 1024, 1)] if q else [(1, 21, 1024, 1), (4, 21, 1024, 1), (16, 21, 1024, 1),
                                                                 (64, 21, 1024, 1), (16, 21, 1024, 2)]
        n_chunks = (1, 4)
    def placed_chunk(P, R, Tc):
        """Synthetic chunk with the parameter-set axis sharded over the mesh (if any)."""
        params, state, inp, ref = synthetic_chunk(P, R, Tc)
        if mesh is not None:
            from acs_jax.batch import shard

            params = jax.tree.map(lambda a: shard.put(np.asarray(a), mesh, 0), params)
            state = jax.tree.map(lambda a: shard.put(np.asarray(a), mesh, 0), state)
        return params, state, inp, ref

    rows = []
    for P, R, Tc, unroll in configs:
        if mesh is not None:
            P = -(-P // mesh.size) * mesh.size  # the sharded parameter-set axis divides evenly
        params, state, inp, ref = placed_chunk(P, R, Tc)
        t0 = time.perf_counter()
        state, s = chunk_metric(params, config, state, inp, ref, unroll=unroll)
        s.n.block_until_ready()
        compile_s = time.perf_counter() - t0
        # after the first chunk every pair has finished coarse alignment: time the kernel
        # that real runs (run_grid) switch to then, with the shared correction clock
        # (compiled here, outside the timing)
        aligned = settled(state)
        kw = (lambda t_: {"aligned": True, "clock": clock_array(config, t_)}) if aligned else (lambda t_: {})
        state, s = chunk_metric(params, config, state, inp, ref, unroll=unroll, **kw(Tc))
        s.n.block_until_ready()
        for n in n_chunks:
            box = [state, 2 * Tc]

            def go():
                st, t_ = box
                for _ in range(n):
                    st, sums = chunk_metric(params, config, st, inp, ref, unroll=unroll, **kw(t_))
                    t_ += Tc
                sums.n.block_until_ready()
                box[:] = [st, t_]

            t = timed(go, repeat=2 if gpu else 5)
            rows.append({"P": P, "R": R, "B": P * R, "chunk": Tc, "unroll": unroll, "T": Tc * n, "compile_s": compile_s,
                         "aligned_kernel": aligned, "samples_per_s": P * R * Tc * n / t})
            state = box[0]
        print(f"  P={P} R={R} chunk={Tc} unroll={unroll}: {rows[-1]['samples_per_s']:.3g} samples/s", file=sys.stderr)
    if gpu and not q:  # one recording length of 10⁶ samples, streamed in 977 chunks of 1024
        P, R, Tc, unroll = 48, 21, 1024, 1
        params, state, inp, ref = synthetic_chunk(P, R, Tc)
        state, s = chunk_metric(params, config, state, inp, ref, unroll=unroll)
        aligned = settled(state)
        kw = (lambda t_: {"aligned": True, "clock": clock_array(config, t_)}) if aligned else (lambda t_: {})
        state, s = chunk_metric(params, config, state, inp, ref, unroll=unroll, **kw(Tc))
        n = 977
        t0 = time.perf_counter()
        for k in range(n):
            state, s = chunk_metric(params, config, state, inp, ref, unroll=unroll, **kw((k + 2) * Tc))
        s.n.block_until_ready()
        t = time.perf_counter() - t0
        rows.append({"P": P, "R": R, "B": P * R, "chunk": Tc, "unroll": unroll, "T": Tc * n, "compile_s": None,
                     "samples_per_s": P * R * Tc * n / t})
    res["kernel"] = rows
    best = max(rows, key=lambda r: r["samples_per_s"])
    res["samples_per_s"] = best["samples_per_s"]
    res["best_config"] = {k: best[k] for k in ("P", "R", "B", "chunk", "unroll", "T")}

    # ---- filter only (like VQF's updateBatch: attitudes out, no metric) ---------------------
    # at its own best configuration: on a CPU every configuration above is timed (the metric
    # kernel's best P need not be the filter's: both are close, and which wins changes from
    # run to run); on a GPU only the metric kernel's best (device time is scarce)
    if gpu:
        cand = [(best["P"], best["R"], best["chunk"], best["unroll"])]
    else:
        cand = sorted({(r["P"], r["R"], r["chunk"], r["unroll"]) for r in rows if r["P"] > 1 and r["T"] == r["chunk"]})
    fo_rows = []
    for P, R, Tc, unroll in cand:
        params, state, inp, ref = placed_chunk(P, R, Tc)
        state, _ = chunk_metric(params, config, state, inp, ref, unroll=unroll)  # align every pair
        assert settled(state)
        state, qs = chunk_quat(params, config, state, inp, unroll=unroll, aligned=True, clock=clock_array(config, Tc))
        qs.block_until_ready()
        box = [state, 2 * Tc]

        def go_q():
            st, t_ = box
            for _ in range(4):
                st, qs = chunk_quat(params, config, st, inp, unroll=unroll, aligned=True, clock=clock_array(config, t_))
                t_ += Tc
            qs.block_until_ready()
            box[:] = [st, t_]

        t = timed(go_q, repeat=2 if gpu else 5)
        fo_rows.append({"P": P, "R": R, "B": P * R, "chunk": Tc, "unroll": unroll, "T": Tc * 4,
                        "samples_per_s": P * R * Tc * 4 / t})
        print(f"  filter only (chunk_quat) P={P} R={R}: {fo_rows[-1]['samples_per_s']:.3g} samples/s", file=sys.stderr)
        del params, state, inp, ref
    fo = max(fo_rows, key=lambda r: r["samples_per_s"])
    res["filter_only"] = fo_rows
    res["filter_only_samples_per_s"] = fo["samples_per_s"]
    res["filter_only_config"] = {**{k: fo[k] for k in ("P", "R", "B", "chunk", "unroll", "T")},
                                 "note": "chunk_quat: (T, P, R, 4) attitudes written, no metric (as VQF's updateBatch)"}

    # ---- bandwidth floor ----------------------------------------------------------------
    io = INPUT_BYTES + REF_BYTES
    per_b = io / best["P"]  # the inputs of R recordings are shared by P parameter sets
    res["bytes_per_sample_io"] = per_b
    res["bytes_per_sample_with_state"] = per_b + 2 * sb
    res["floor_samples_per_s_io"] = bw / per_b
    res["floor_samples_per_s_with_state"] = bw / (per_b + 2 * sb)
    res["fraction_of_floor_io"] = best["samples_per_s"] / res["floor_samples_per_s_io"]
    res["fraction_of_floor_with_state"] = best["samples_per_s"] / res["floor_samples_per_s_with_state"]

    # ---- BROAD: the 21 trials end to end, and a sweep --------------------------------
    files = broad_files()
    if files:
        from acs_jax.io.broad import load_broad

        recs = [load_broad(f) for f in files]
        if q:
            recs = [r.slice(0, QUICK_LEN) for r in recs]  # quick: start-up rest + the first movements
        batch = make_batch(recs)
        p = FilterParams.default()
        chunk = configs[0][2]
        run_grid(p, config, batch.select(range(batch.R)), chunk=chunk, progress=False, mesh=mesh)  # warm-up/compile
        t = timed(lambda: run_grid(p, config, batch, chunk=chunk, progress=False, mesh=mesh), repeat=1 if not q else 2)
        res["broad"] = {"trials": batch.R, "samples": batch.n_samples, "padded_samples": batch.T * batch.R, "wall_s": t,
                        "samples_per_s": batch.n_samples / t, "truncated_to": QUICK_LEN if q else None}
        n_sets = args.sweep_sets or (10000 if gpu else 16)  # 16 = P of a compiled CPU config
        grid, _ = grid_params(p, {"acc_noise": np.geomspace(0.005, 0.5, n_sets)})
        max_pairs = (1 << 18) if gpu else n_sets * batch.R  # CPU: all sets × trials in one batch
        def run_sweep():
            return sweep(grid, config, batch, names=("acc_noise",), max_pairs=max_pairs, chunk=chunk, unroll=1, mesh=mesh,
                         progress=False)

        t0 = time.perf_counter()
        r = run_sweep()
        ts_first = ts = time.perf_counter() - t0
        # the first call compiled the (sets × trials) kernel: time a second, warm one
        t0 = time.perf_counter()
        r = run_sweep()
        ts = time.perf_counter() - t0
        res["sweep"] = {"sets": n_sets, "trials": batch.R, "samples": batch.n_samples * n_sets,
                        "padded_samples": batch.T * batch.R * n_sets, "wall_s": ts,
                        "samples_per_s": batch.n_samples * n_sets / ts, "first_call_wall_s": ts_first,
                        "best_mean_total_deg": float(r.mean[:, 0].min()), "max_pairs": max_pairs}
        if not gpu:  # projection of the 10 000-set sweep at this rate
            res["sweep"]["projected_10000_sets_s"] = ts / n_sets * 10000
        vq_in = np.concatenate([rr.gyr for rr in recs]), np.concatenate([rr.acc for rr in recs]), np.concatenate([rr.mag for rr in recs])
        fs = recs[0].sample_rate
    else:
        print("BROAD data not found: peers on synthetic data, no BROAD rows", file=sys.stderr)
        rng = np.random.default_rng(0)
        n = 200_000
        vq_in = rng.normal(0, 0.3, (n, 3)), rng.normal(0, 0.3, (n, 3)) + [0, 0, 9.81], rng.normal(0, 1, (n, 3)) + [0, 20, -40]
        fs = 286.0

    # ---- peers ---------------------------------------------------------------------------
    import vqf

    gyr, acc, mag = (np.ascontiguousarray(a, np.float64) for a in vq_in)
    if q:
        gyr, acc, mag = gyr[:200_000], acc[:200_000], mag[:200_000]

    def run_vqf():
        vqf.VQF(1.0 / fs).updateBatch(gyr, acc, mag)

    tv = timed(run_vqf, repeat=2)
    res["vqf_samples_per_s"] = len(gyr) / tv
    try:
        import imufusion

        n_f = 20_000 if q else 100_000
        g_deg, a_g, m_f = np.rad2deg(gyr[:n_f]), acc[:n_f] / 9.81, mag[:n_f]

        def run_fusion():
            ahrs = imufusion.Ahrs()
            ahrs.set_sample_period(1.0 / fs)
            for k in range(n_f):
                ahrs.update(g_deg[k], a_g[k], m_f[k])

        tf = timed(run_fusion, repeat=1)
        res["fusion_samples_per_s"] = n_f / tf
        res["fusion_note"] = "imufusion.Ahrs.update per sample from Python (no batch API): includes call overhead"
    except ImportError:
        res["fusion_samples_per_s"] = None
    res["naive_jax"] = naive_jax(np, jax, gpu, q)
    res["naive_jax_samples_per_s"] = max(r["samples_per_s"] for r in res["naive_jax"])
    res["ratio_vs_vqf"] = res["samples_per_s"] / res["vqf_samples_per_s"]
    res["filter_only_ratio_vs_vqf"] = res["filter_only_samples_per_s"] / res["vqf_samples_per_s"]
    if "broad" in res:
        res["broad_ratio_vs_vqf"] = res["broad"]["samples_per_s"] / res["vqf_samples_per_s"]
    res.update(peak_memory(dev))
    res["total_wall_s"] = time.perf_counter() - t_start

    print_table(rows, ["P", "R", "B", "chunk", "unroll", "T", "compile_s", "samples_per_s"])
    print()
    for k in ("samples_per_s", "filter_only_samples_per_s", "vqf_samples_per_s", "fusion_samples_per_s",
              "naive_jax_samples_per_s", "ratio_vs_vqf", "filter_only_ratio_vs_vqf",
              "bandwidth_bytes_per_s", "floor_samples_per_s_io", "fraction_of_floor_io", "floor_samples_per_s_with_state",
              "fraction_of_floor_with_state", "device_peak_bytes", "host_rss_peak_bytes", "total_wall_s"):
        if res.get(k) is not None:
            print(f"{k:32s} {res[k]:.4g}")
    for k in ("broad", "sweep"):
        if k in res:
            print(k, json.dumps(res[k]))
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from acs_jax.atomic import atomic_write

    with atomic_write(args.json) as f:
        json.dump(res, f, indent=1)
    return 0


def naive_jax(np, jax, gpu, quick):
    """A naive batched quaternion filter (Mahony-type, gyro + accelerometer, gain k):
    ``q ← normalise(q ⊗ exp((ω + k · (â × v̂)) dt))``, ``v̂ = R(q)ᵀ e_z`` — for reference."""
    import jax.numpy as jnp

    from acs_jax.rotation import quat_exp, quat_mul, quat_normalize, quat_rotate_inv

    def stepf(q, x):
        g, a = x
        v = quat_rotate_inv(q, jnp.asarray([0.0, 0.0, 1.0], jnp.float32))
        an = a / jnp.linalg.norm(a, axis=-1, keepdims=True)
        w = g + 1.0 * jnp.cross(an, v)
        return quat_normalize(quat_mul(q, quat_exp(w * (1 / 286)))), None

    @jax.jit
    def f(q, g, a):
        return jax.lax.scan(stepf, q, (g, a))[0]

    out = []
    for B, Tc in ([(4096, 512)] if quick else [(1024, 1024), (16384, 256)]) if not gpu else [(1 << 16, 1024), (1 << 20, 256)]:
        rng = np.random.default_rng(0)
        g = jnp.asarray(rng.normal(0, 0.3, (Tc, B, 3)), jnp.float32)
        a = jnp.asarray(rng.normal(0, 0.3, (Tc, B, 3)) + [0, 0, 9.81], jnp.float32)
        q0 = jnp.tile(jnp.asarray([1.0, 0, 0, 0], jnp.float32), (B, 1))
        f(q0, g, a).block_until_ready()
        from _common import timed

        t = timed(lambda: f(q0, g, a).block_until_ready(), repeat=2)
        out.append({"B": B, "T": Tc, "samples_per_s": B * Tc / t})
    return out


if __name__ == "__main__":
    raise SystemExit(main())
