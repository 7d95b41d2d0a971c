"""Corpus tuning with leave-one-group-out (issue 15 item 3): tune on a corpus, judge on the group left out.

Groups (coarse, so that the run fits a 2-core CPU; :mod:`acs_jax.tune.corpus`):

* ``BROAD``: the 21 trials at 286 Hz and decimated by 3 (95 Hz), two parts (one schedule each);
* ``Rasteiro``: the raw 9-axis files of the slow runs (eV50p, V_300) resampled to 100 Hz, reference
  pre-aligned per trial on VQF offline's 9D output (:func:`acs_jax.tune.corpus.align_reference`);
* ``sim``: the four simulated disturbance scenarios at 50 and 100 Hz, seeds 100, 101 (training)
  and 200 (validation) — never the benchmark's seeds 0, 1, 2;
* ``hand`` (since session 15): the simulated fast hand-moved sensor, clean and ferrous field, at 40 and
  107 Hz, the same seeds; held out, it is judged on the benchmark's hand-moved trials at 40, 90, 107 and
  125 Hz.

Inside every training group, every 4th source trial (sim: seed 200) is an inner validation
set: early stopping selects on it, never on the held-out group. The loss is the mean of the
groups' losses, each relative to its value at the defaults (``relative=True``: a group with large
errors, such as Rasteiro's against its robot reference, weighs no more than BROAD), each group's
weight split evenly over its parts, plus ``λ Σ (θ − θ₀)²`` towards the defaults
(:class:`acs_jax.tune.multi.CorpusTrainer`).

For each group G: tune on the other groups, then run the defaults, the tuned set and VQF online
on G's *benchmark* trials (``benchmarks/generalisation.py``'s builders: full-length BROAD at
286 and 48 Hz, all Rasteiro files scored with the per-filter alignment fit, the simulated
scenarios at 50/100/300 Hz and the hand-moved ones at 40/90/107/125 Hz with seeds 0…2). Then one fit on all
groups: the candidate defaults.

With ``--groups fine`` BROAD is three groups by type instead of one (``BROAD-rotation``,
``BROAD-translation``, ``BROAD-disturbed``: the issue's "BROAD group type"; tapping, vibration and the
magnets share one group, BROAD having one to four trials of each kind), each held out in turn and judged on
its own benchmark trials at 286 and 48 Hz.

Defaults (session 12): ``--groups fine --reduce worst``. With them no 9D fold moved off the defaults (no step
of the descent was better than the defaults on every training part's inner validation, so the held-out group
was never worse), and one 6D fold of five moved (BROAD-translation held out: 0.01° worse there)
(``benchmarks/RESULTS.md`` → Corpus tuning). The session-7…11 runs used ``--groups dataset --reduce mean``
(moved, and worse on held-out BROAD and sim).
Session 13 adds ``--margin 1`` (default): a step counts only if every training part gains by more than one
standard error of its change over its own inner-validation recordings (the one-standard-error rule,
:mod:`acs_jax.tune.multi`); ``--margin 0`` is the session-12 selection.

    python benchmarks/corpus_tuning.py [--quick] [--modes 9d,6d] [--groups fine|dataset] [--reduce worst|mean] [--margin Z] [--steps N] [--json OUT]

Writes ``benchmarks/results/corpus_tuning.json``, the LOGO-tuned files
``benchmarks/results/corpus_logo/<group>[_6d].toml`` and the candidates
``configs/corpus_candidate[_6d].toml`` (``[config]`` = the shipped schedule in Hz).
``--quick`` (tiny data, two steps, files under a temporary folder) is for tests.
"""

from __future__ import annotations

import argparse
import platform
import re
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks._common import machine, revision, write_json  # noqa: E402

CHUNK = 4096  # samples per compiled chunk when running our filter for evaluation
FREE_9D = ("gyr_noise", "acc_noise", "acc_lp_earth_hz", "acc_lp_earth_damping", "acc_gate_threshold", "acc_gate_gain",
           "mag_noise", "mag_norm_threshold", "mag_dip_threshold", "mag_gate_gain", "mag_ref_tau",
           "mag_innov_threshold", "mag_new_time",
           "bias_noise", "bias_rest_noise", "bias_motion_gain", "rest_gyr_threshold", "init_tilt_std", "init_yaw_std")
FREE_6D = tuple(n for n in FREE_9D if not n.startswith("mag_") and n != "init_yaw_std")
# Rasteiro trains on its slow runs only (README: the 500-1500 mm/s runs' 15 Hz reference matches the gyro
# poorly); as a held-out group it is judged on all 58 files, slow and fast apart
RASTEIRO_TRAIN_SPEEDS = ("eV50p", "V_300")


def log(msg):
    print(msg, flush=True)


# ============================================================================ corpus (training)
def build_corpus(quick: bool, fine: bool = False):
    """``{group: [CorpusPart]}`` of the training corpus; ``fine``: BROAD as three groups by type
    (``BROAD-rotation``, ``BROAD-translation``, ``BROAD-disturbed``; :func:`acs_jax.tune.corpus.broad_type`)."""
    from acs_jax.tune import corpus as C
    from acs_jax.tune.config import data_root
    from benchmarks.generalisation import vqf_offline

    root = data_root()
    t0 = time.perf_counter()
    if quick:
        b = [r.slice(0, 286 * 40) for r in C.broad_recordings(root)[:4]]
        ras = [r for r, _ in C.rasteiro_recordings(root, speeds=("eV50p",))][:4]
        sims = [C.sim_part(50.0, seeds=(100,), val_seeds=(200,), seconds=20.0, kinds=("field_step",))]
        hands = [C.hand_part(40.0, seeds=(100,), val_seeds=(200,), seconds=20.0, kinds=("hand_clean",))]
        every = 2
    else:
        b = C.broad_recordings(root)
        ras = [r for r, _ in C.rasteiro_recordings(root, speeds=RASTEIRO_TRAIN_SPEEDS)]
        sims = [C.sim_part(50.0, val_seeds=(200,)), C.sim_part(100.0, val_seeds=(200,))]
        hands = [C.hand_part(40.0, val_seeds=(200,)), C.hand_part(107.0, val_seeds=(200,))]
        every = 4
    # BROAD as one group, or (fine) one group per type with at least two trials to split
    broad = {"BROAD": b} if not fine else {f"BROAD-{t}": s for t, s in C.broad_by_type(b).items() if len(s) >= 2}
    groups = {g: [C.broad_part(recs, k, every=every, group=g) for k in (1, 3)] for g, recs in broad.items()}
    # Rasteiro's reference pre-aligned on VQF offline's 9D output (independent of our parameters)
    groups["Rasteiro"] = [C.rasteiro_part(ras, reference=lambda r: vqf_offline(r, True), every=every)]
    groups["sim"] = sims
    groups["hand"] = hands  # the fast hand-moved sensor at the unseen rates (since session 15)
    for g, parts in groups.items():
        for p in parts:
            p.weight = 1.0 / len(parts)  # every group weighs the same in the corpus loss
            log(f"  {p.name:14s} train {len(p.train):3d} ({sum(r.n for r in p.train):8d} samples), "
                f"val {len(p.val):3d}, window {p.seg_len} samples, weight {p.weight:.2f}")
    log(f"corpus built in {time.perf_counter() - t0:.0f} s")
    return groups


def windows_per_step(part, quick: bool) -> int:
    if quick:
        return 8
    # about 1.3e5 window-samples per part and step (the 286 Hz part: 64 windows of 1984 samples)
    return int(max(16, min(64, round(1.3e5 / part.seg_len))))


# ============================================================================ evaluation (held-out)
def eval_trials(quick: bool, seeds: int, fine: bool = False):
    """``{eval group: (trials, align)}``: the benchmark's trials (generalisation.py's builders)."""
    from acs_jax.sim.decimate import decimate
    from benchmarks import generalisation as G

    b = [r for r, _ in G.broad_trials(quick)]
    if quick:
        b = [r.slice(0, 286 * 40) for r in b[:2]]
    ras = G.rasteiro_trials(quick)
    if quick:
        ras = ras[:2] + ras[-2:]
    if quick:
        from acs_jax.sim.disturbances import disturbance_recordings
        from acs_jax.sim.hand_motion import hand_recordings

        sim = [r for r, _ in disturbance_recordings((0,), (50.0, 300.0), 20.0, ("field_step",))]
        hand = [r for r, _ in hand_recordings((0,), (40.0,), 20.0, ("hand_clean",))]
    else:
        from acs_jax.sim.hand_motion import HAND_SCENARIOS

        sim, hand = [], []
        for r, (g,) in G.sim_trials(False, seeds):  # groups sim/<kind>/<rate>Hz
            (hand if g.split("/")[1] in HAND_SCENARIOS else sim).append(r)
    out = {"BROAD@286Hz": (b, False), "BROAD@48Hz": ([decimate(r, 6) for r in b], False)}
    if fine:
        from acs_jax.tune.corpus import broad_by_type

        for t, sub in broad_by_type(b).items():
            out[f"BROAD-{t}@286Hz"] = (sub, False)
            out[f"BROAD-{t}@48Hz"] = ([decimate(r, 6) for r in sub], False)
    out["Rasteiro slow"] = ([r for r, g in ras if g[0].endswith("/slow")], True)
    out["Rasteiro fast"] = ([r for r, g in ras if g[0].endswith("/fast")], True)
    for rate in sorted({round(r.sample_rate) for r in sim}):
        out[f"sim@{rate}Hz"] = ([r for r in sim if round(r.sample_rate) == rate], False)
    for rate in sorted({round(r.sample_rate) for r in hand}):
        out[f"hand@{rate}Hz"] = ([r for r in hand if round(r.sample_rate) == rate], False)
    return out


def eval_groups_of(group: str, names) -> list[str]:
    return [n for n in names if n.split("@")[0].split(" ")[0] == group]


def run_ours(params, config, rec, use_mag):
    from acs_jax.filter import Quaternions, run
    from benchmarks.generalisation import np_inputs

    c = config.replace(use_mag=use_mag).for_rate(rec.sample_rate)
    n_pad = -(-rec.n // CHUNK) * CHUNK
    q = run(params, c, np_inputs(rec, n_pad), reducer=Quaternions(), chunk=CHUNK)
    return np.asarray(q, np.float64)[: rec.n]


def figures(fn, trials, align, use_mag) -> dict:
    """Mean over trials of the judged RMSE (9D: total and heading; 6D: inclination), deg."""
    from benchmarks.generalisation import score

    rows = [score(fn(r, use_mag), r, use_mag, align) for r in trials]
    if use_mag:
        return {"total": float(np.mean([x["total"] for x in rows])),
                "heading": float(np.mean([x["heading"] for x in rows])), "n": len(rows),
                "per_trial_total": [float(x["total"]) for x in rows]}
    return {"inclination": float(np.mean([x["inclination"] for x in rows])), "n": len(rows),
            "per_trial_inclination": [float(x["inclination"]) for x in rows]}


# ============================================================================ fits
def fit(groups, held: str | None, use_mag: bool, args, parts_cache: dict):
    from acs_jax.filter.config import FilterConfig
    from acs_jax.tune.free import FreeSet
    from acs_jax.tune.losses import LossSpec
    from acs_jax.tune.multi import CorpusTrainer, part_data
    from acs_jax.tune.train import TrainSettings

    base = FilterConfig.shipped().replace(use_mag=use_mag)
    from acs_jax.tune.corpus import training_parts

    parts = []
    for p in training_parts(groups, held):  # the held-out group enters neither training nor validation
        key = (p.name, use_mag)
        if key not in parts_cache:
            parts_cache[key] = part_data(p, base, segments_per_step=windows_per_step(p, args.quick))
        parts.append(parts_cache[key])
    spec = LossSpec() if use_mag else LossSpec.for_6d()
    free = FreeSet(FREE_9D if use_mag else FREE_6D)
    s = TrainSettings(steps=args.steps, lr=args.lr, lr_final=0.1, clip=1.0, seed=0, chunk=64,
                      eval_every=args.eval_every, patience=args.patience, use_mag=use_mag,
                      prior_weight=args.prior_weight)
    from acs_jax.filter.files import load_filter

    start = load_filter(None, use_mag=use_mag)[0]  # the mode's shipped defaults (6D: configs/default_6d.toml)
    tr = CorpusTrainer(start, free, parts, spec, s, relative=True, reduce=args.reduce, temperature=args.temperature,
                       margin=args.margin)
    res = tr.fit(log=log)
    return tr, res


def moved(tr, res) -> dict:
    """Raw-space change θ − θ₀ per free parameter (log of a positive, logit of a bounded one)
    and the values before and after, sorted by |change|."""
    th0, th = tr.theta0()["filter"], res.theta["filter"]
    p0, p1 = tr.params_of(tr.theta0()), tr.params_of(res.theta)
    rows = {n: {"raw_change": float(np.asarray(th[n]) - np.asarray(th0[n])), "default": float(p0.value(n)),
                "tuned": float(p1.value(n))} for n in th}
    return dict(sorted(rows.items(), key=lambda kv: -abs(kv[1]["raw_change"])))


def save(path: Path, tr, res, use_mag, held, meta_extra):
    from acs_jax.filter.config import FilterConfig
    from acs_jax.filter.files import save_filter_params

    best = next(h for h in res.history if h["step"] == res.best_step)
    meta = {"made_by": "benchmarks/corpus_tuning.py", "mode": "9D" if use_mag else "6D",
            "held_out_group": held or "none (all groups)",
            "trained_on": [p.name for p in tr.parts], "free": list(tr.free.filter),
            "prior_weight": float(tr.s.prior_weight), "reduce": tr.reduce, "steps_done": res.steps_done, "best_step": res.best_step,
            "train_deg": best["train"], "inner_val_deg": best["val"] if best["val"] is not None else float("nan"),
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")}
    meta.update(meta_extra)
    header = ("acs_jax filter parameters tuned on a corpus by benchmarks/corpus_tuning.py "
              f"({'all groups' if held is None else 'leave-one-group-out: ' + held + ' held out'}).\n"
              "Read with acs_jax.filter.files.load_filter; [tuning] records how they were made.")
    path.parent.mkdir(parents=True, exist_ok=True)
    save_filter_params(path, tr.params_of(res.theta), extra_tables={"tuning": meta}, header=header,
                       config=FilterConfig.shipped().replace(use_mag=use_mag))


# ============================================================================ main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny corpus, two steps, files in a temporary folder")
    ap.add_argument("--modes", default="9d,6d")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--eval-every", type=int, default=None)
    ap.add_argument("--patience", type=int, default=2)
    ap.add_argument("--lr", type=float, default=0.08)
    ap.add_argument("--prior-weight", type=float, default=1e-3)
    ap.add_argument("--reduce", choices=("mean", "worst"), default="worst",
                    help="corpus loss over the training parts: 'worst' (default) their smooth maximum (group-robust: "
                         "a step must help the part that gains least), and the kept step is the one with the smallest "
                         "worst inner-validation change, so a set worse than the defaults on any training part's "
                         "validation is never kept; 'mean' the mean of the relative changes, selected on the mean")
    ap.add_argument("--temperature", type=float, default=0.02, help="--reduce worst: temperature of the smooth maximum")
    ap.add_argument("--margin", type=float, default=1.0,
                    help="--reduce worst: a step is kept only if every training part's inner-validation change plus "
                         "this many of its standard errors (over the part's recordings) is below the defaults' "
                         "(default 1: the one-standard-error rule; 0: none, the session-12 runs)")
    ap.add_argument("--seeds", type=int, default=3, help="benchmark sim seeds to evaluate on (0 … N−1)")
    ap.add_argument("--groups", choices=("dataset", "fine"), default="fine",
                    help="what a fold holds out: 'fine' (default) BROAD split by group type (BROAD-rotation, "
                         "BROAD-translation, BROAD-disturbed) beside Rasteiro, sim and hand, or 'dataset': a whole "
                         "dataset (BROAD, Rasteiro, sim, hand)")
    ap.add_argument("--folds", default=None, help="comma-separated groups to hold out, and 'all' (default: every group, then all)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--out-dir", default=None, help="LOGO files (default benchmarks/results/corpus_logo)")
    ap.add_argument("--candidate-dir", default=None, help="candidate files (default configs/)")
    args = ap.parse_args(argv)
    if args.reduce != "worst":
        args.margin = 0.0  # the margin is a rule of the worst-part selection
    args.steps = args.steps if args.steps is not None else (2 if args.quick else 30)
    args.eval_every = args.eval_every if args.eval_every is not None else (1 if args.quick else 10)
    tmp = Path(tempfile.mkdtemp(prefix="corpus_tuning_")) if args.quick else None
    out_dir = Path(args.out_dir) if args.out_dir else (tmp if tmp else ROOT / "benchmarks" / "results" / "corpus_logo")
    cand_dir = Path(args.candidate_dir) if args.candidate_dir else (tmp if tmp else ROOT / "configs")
    json_path = Path(args.json) if args.json else ((tmp / "corpus_tuning.json") if tmp else
                                                  ROOT / "benchmarks" / "results" / "corpus_tuning.json")
    t_start = time.perf_counter()
    global REV
    REV = revision()  # at the start: the filter code this run imports
    import jax

    # compiled steps are kept between runs (the per-part gradients take ~1 min each to compile on 2 cores)
    jax.config.update("jax_compilation_cache_dir", str(Path(tempfile.gettempdir()) / "acs_jax_corpus_cache"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.0)
    from acs_jax.filter.config import FilterConfig
    from benchmarks.generalisation import vqf_online

    fine = args.groups == "fine"
    groups = build_corpus(args.quick, fine)
    evals = eval_trials(args.quick, args.seeds, fine)
    log("evaluation groups: " + ", ".join(f"{k} ({len(v[0])})" for k, v in evals.items()))
    folds = [f for f in args.folds.split(",") if f] if args.folds else [*groups, "all"]
    from acs_jax.filter.files import load_filter

    shipped = FilterConfig.shipped()
    out = {"benchmark": "corpus_tuning", "modes": {}}
    parts_cache: dict = {}
    for mode in args.modes.split(","):
        use_mag = mode.lower() == "9d"
        defaults = load_filter(None, use_mag=use_mag)[0]  # 6D: configs/default_6d.toml
        res_mode = {"reference": {}, "folds": {}}
        # defaults and VQF online on every evaluation group (they do not depend on the fold)
        for eg, (trials, align) in evals.items():
            t0 = time.perf_counter()
            d = figures(lambda r, m: run_ours(defaults, shipped, r, m), trials, align, use_mag)
            v = figures(vqf_online, trials, align, use_mag)
            res_mode["reference"][eg] = {"defaults": d, "VQF online": v}
            log(f"[{mode}] {eg}: defaults {_fmt(d)}, VQF online {_fmt(v)} ({time.perf_counter() - t0:.0f} s)")
        for fold in folds:
            held = None if fold == "all" else fold
            log(f"[{mode}] fit: {'all groups' if held is None else held + ' held out'}")
            tr, res = fit(groups, held, use_mag, args, parts_cache)
            best = next(h for h in res.history if h["step"] == res.best_step)
            p_t = tr.params_of(res.theta)
            targets = list(evals) if held is None else eval_groups_of(held, evals)
            ev = {}
            for eg in targets:
                trials, align = evals[eg]
                ev[eg] = figures(lambda r, m: run_ours(p_t, shipped, r, m), trials, align, use_mag)
                log(f"[{mode}] {fold}: {eg} tuned {_fmt(ev[eg])} vs defaults {_fmt(res_mode['reference'][eg]['defaults'])}")
            fname = f"{'corpus_candidate' if held is None else held}{'' if use_mag else '_6d'}.toml"
            path = (cand_dir if held is None else out_dir) / fname
            save(path, tr, res, use_mag, held, {"held_out_deg": {re.sub(r"[^A-Za-z0-9_]", "_", k): _judged(v, use_mag) for k, v in ev.items()}})
            res_mode["folds"][fold] = {
                "held_out": held, "trained_on": [p.name for p in tr.parts], "file": _rel(path),
                "train_defaults": res.history[0]["train"], "train_tuned": best["train"],
                "inner_val_defaults": res.history[0]["val"], "inner_val_tuned": best["val"],
                "best_step": res.best_step, "steps_done": res.steps_done, "stopped_early": res.stopped_early,
                "seconds": res.seconds, "eval": ev, "moved": moved(tr, res), "history": res.history}
            log(f"[{mode}] {fold}: train {res.history[0]['train']:.3f} -> {best['train']:.3f}, best step "
                f"{res.best_step}, {res.seconds:.0f} s; wrote {_rel(path)}")
        out["modes"][mode] = res_mode
    md = table(out)
    log("\n" + md)
    seconds = time.perf_counter() - t_start
    mach = machine()
    rev = REV
    out.update({"commit": rev, "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": mach,
                "platform": platform.platform(),
                "command": "python benchmarks/corpus_tuning.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                "settings": {"steps": args.steps, "eval_every": args.eval_every, "patience": args.patience,
                             "lr": args.lr, "lr_final": 0.1, "prior_weight": args.prior_weight, "reduce": args.reduce, "temperature": args.temperature, "margin": args.margin,
                             "groups": args.groups, "free_9d": list(FREE_9D), "free_6d": list(FREE_6D)},
                "seconds": seconds, "markdown": md})
    write_json(json_path, out)
    log(f"total {seconds:.0f} s; wrote {json_path}")
    return out


REV = "unknown"


def _judged(fig, use_mag):
    return fig["total"] if use_mag else fig["inclination"]


def _fmt(fig):
    if "total" in fig:
        return f"{fig['total']:.2f}° (heading {fig['heading']:.2f}°)"
    return f"{fig['inclination']:.2f}°"


def _rel(p: Path) -> str:
    try:
        return str(p.resolve().relative_to(ROOT))
    except ValueError:
        return str(p)


def table(out) -> str:
    lines = []
    for mode, r in out["modes"].items():
        use_mag = mode.lower() == "9d"
        what = "9D total RMSE (deg)" if use_mag else "6D inclination RMSE (deg)"
        lines += [f"**{mode.upper()}: {what}**", "",
                  "| fit | train (defaults → tuned) | inner val (defaults → tuned) | best step | evaluated on | n | "
                  "defaults | tuned | candidate | VQF online |",
                  "|---|---|---|---:|---|---:|---:|---:|---:|---:|"]
        cand = r["folds"].get("all")
        for fold, f in r["folds"].items():
            iv = "-" if f["inner_val_tuned"] is None else f"{f['inner_val_defaults']:.3f} → {f['inner_val_tuned']:.3f}"
            for eg, fig in f["eval"].items():
                ref = r["reference"][eg]
                c = _judged(cand["eval"][eg], use_mag) if cand and eg in cand["eval"] else float("nan")
                lines.append(f"| {'all groups' if f['held_out'] is None else f['held_out'] + ' out'} | "
                             f"{f['train_defaults']:.3f} → {f['train_tuned']:.3f} | {iv} | {f['best_step']} | {eg} | "
                             f"{fig['n']} | {_judged(ref['defaults'], use_mag):.3f} | {_judged(fig, use_mag):.3f} | "
                             f"{c:.3f} | {_judged(ref['VQF online'], use_mag):.3f} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
