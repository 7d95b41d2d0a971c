"""The optimisation loop: Adam (optax) on the free raw parameters, with validation,
early stopping, atomic checkpoints and exact resumption.

One step: choose a mini-batch (``batch_recordings`` training recordings, then
``segments_per_step`` of their time windows, from ``numpy.random.default_rng([seed, step])``
so a run is deterministic and a resumed run draws the same batches), evaluate
``value_and_grad`` of :func:`acs_jax.tune.segments.segment_loss`, clip the global
gradient norm, apply Adam, and pass the segments' final states on as warm starts.
Every ``eval_every`` steps the exact BROAD RMSE of the training and validation
recordings is computed by a full sequential pass (which also refreshes the warm starts);
the best parameters by validation loss (training loss without validation) are kept and
training stops after ``patience`` evaluations without improvement.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from acs_jax.atomic import atomic_path
from acs_jax.filter.config import FilterConfig
from acs_jax.tune.free import FreeSet
from acs_jax.tune.losses import LossSpec
from acs_jax.tune.objective import TuneData
from acs_jax.tune.segments import advance_starts, boundary_states, make_segments, segment_loss

__all__ = ["TrainSettings", "TrainResult", "Trainer", "rmse_from_sums", "recording_values"]


@dataclass(frozen=True)
class TrainSettings:
    """The ``[optimizer]`` and ``[tune]`` numbers of a tuning config."""

    steps: int = 100
    lr: float = 0.05
    lr_final: float = 1.0  # cosine decay of the learning rate to lr·lr_final at the last step (1 = constant)
    clip: float = 1.0
    seed: int = 0
    seg_len: int = 2048
    chunk: int = 64
    batch_recordings: int = 0  # 0 = all training recordings every step
    segments_per_step: int = 0  # 0 = all segments of the chosen recordings
    eval_every: int = 10
    patience: int = 5
    checkpoint_every: int = 10
    use_mag: bool = True
    prior_weight: float = 0.0  # λ of the regularisation towards the start values: λ Σ (θ − θ₀)² over the free raw values


@dataclass
class TrainResult:
    theta: dict  # best parameters (by validation loss)
    final_theta: dict | None = None  # parameters after the last step
    history: list = field(default_factory=list)
    best_step: int = 0
    steps_done: int = 0
    stopped_early: bool = False
    seconds: float = 0.0
    n_evals_filter: int = 0  # filter passes over the training set (forward-equivalent units)


def rmse_from_sums(sq, n):
    """Per-recording (total, heading, inclination) RMSE in degrees from squared-error sums."""
    return np.rad2deg(np.sqrt(np.asarray(sq) / np.maximum(np.asarray(n), 1.0)[:, None]))


def _flat(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def _unflat(template, leaves):
    td = jax.tree.structure(template)
    return jax.tree.unflatten(td, [jnp.asarray(l, dtype=jnp.asarray(t).dtype) for l, t in zip(leaves, jax.tree.leaves(template))])


def _optimizer(lr: float, clip: float, lr_final: float = 1.0, steps: int = 1):
    """Adam on the raw parameters after clipping the global gradient norm to ``clip``;
    the rate follows a cosine from ``lr`` to ``lr · lr_final`` over ``steps``."""
    rate = lr if lr_final == 1.0 else optax.cosine_decay_schedule(lr, max(steps, 1), alpha=lr_final)
    return optax.chain(optax.clip_by_global_norm(clip), optax.adam(rate))


# Module-level jitted functions (static: the hashable settings), so every Trainer with the
# same settings and shapes shares one compilation (resumed runs, CV folds, tests).
def prior_penalty(theta, theta0, weight: float):
    """``λ Σ (θ − θ₀)²`` over the free raw values (log of a positive parameter, logit of a
    bounded one: a relative change costs the same at any scale) — a pull towards the prior
    (the start values) that keeps what the data does not ask for where it was."""
    if weight == 0.0:
        return 0.0
    d = jax.tree.map(lambda a, b: jnp.sum((a - b) ** 2), theta, theta0)
    return weight * sum(jax.tree.leaves(d))


@partial(jax.jit, static_argnames=("free", "spec", "config", "chunk", "opt", "prior_weight"))
def _train_step(theta, opt_state, idx, starts, w, params, calib, seg, free, spec, config, chunk, opt, theta0,
                prior_weight):
    def loss_fn(th):
        p, c = free.merge(th, params, calib)
        loss, aux = segment_loss(p, config, c, seg, idx, starts, spec, chunk, w)
        return loss + prior_penalty(th, theta0, prior_weight), aux

    (loss, (per, finals)), g = jax.value_and_grad(loss_fn, has_aux=True)(theta)
    upd, opt_state = _optimizer(*opt).update(g, opt_state, theta)
    theta = optax.apply_updates(theta, upd)
    starts = advance_starts(starts, finals, idx, seg.n_seg)
    return theta, opt_state, starts, loss, optax.global_norm(g)


@partial(jax.jit, static_argnames=("free", "seg_len", "config"))
def _exact(theta, data, params, calib, free, seg_len, config):
    p, c = free.merge(theta, params, calib)
    return boundary_states(p, config, c, data, seg_len)


def _anon(d: TuneData) -> TuneData:
    """The same data without names (names are static: they would force recompilation)."""
    return TuneData(d.inputs, d.q_ref, d.mask, d.has_ref)


def recording_values(r, spec: LossSpec) -> np.ndarray:
    """Each recording's selection value from its RMSE ``r`` (deg, (R, 3): total, heading,
    inclination): the spec's weighted mean of the RMSEs (``reduce="rmse"``) or weighted sum
    of the squared errors in rad² (else). Their mean is the selection value of a set."""
    r = np.asarray(r, np.float64)
    w = np.array([spec.w_total, spec.w_heading, spec.w_inclination])
    if spec.reduce == "rmse":
        return (r * w).sum(1) / max(w.sum(), 1e-12)
    return (np.deg2rad(r) ** 2 * w).sum(1)


class Trainer:
    """Fit ``free`` entries of ``(params, calib)`` on ``train`` (validated on ``val``)."""

    def __init__(self, params, calib, free: FreeSet, train: TuneData, val: TuneData | None, spec: LossSpec,
                 settings: TrainSettings, config: FilterConfig | None = None):
        self.base_params, self.base_calib, self.free = params, calib, free
        # the structure is fixed while tuning; ``settings.use_mag`` decides 9D or 6D
        self.config = config = (FilterConfig() if config is None else config).replace(use_mag=bool(settings.use_mag))
        self.train, self.val, self.spec, self.s = train, val, spec, settings
        s = settings
        if train.length % s.seg_len:
            raise ValueError(f"data length {train.length} is not a multiple of seg_len {s.seg_len}")
        if s.seg_len % s.chunk:
            raise ValueError(f"seg_len {s.seg_len} is not a multiple of chunk {s.chunk}")
        self.seg = make_segments(train, s.seg_len)
        # the judged RMSE component (shown in the progress bar): total, or inclination for 6D losses
        self.comp = 0 if (spec.w_total > 0 or spec.w_heading > 0) else 2
        self._opt_args = (s.lr, s.clip, s.lr_final, s.steps)
        self.opt = _optimizer(*self._opt_args)
        self.n_rec = train.n
        self.n_seg = self.seg.n_seg
        nb = self.n_rec if s.batch_recordings <= 0 else min(s.batch_recordings, self.n_rec)
        self.n_batch_rec = nb
        self.n_batch_seg = nb * self.n_seg if s.segments_per_step <= 0 else min(s.segments_per_step, nb * self.n_seg)
        theta0 = free.theta(params, calib)
        self._train_step = lambda theta, opt_state, idx, starts, w: _train_step(
            theta, opt_state, idx, starts, w, params, calib, self.seg, free, spec, config, s.chunk, self._opt_args,
            theta0, float(s.prior_weight))
        self._exact = lambda theta, data: _exact(theta, _anon(data), params, calib, free, s.seg_len, config)

    # ------------------------------------------------------------------ pieces
    def theta0(self):
        return self.free.theta(self.base_params, self.base_calib)

    def params_of(self, theta):
        return self.free.merge(theta, self.base_params, self.base_calib)

    def batch(self, step: int):
        rng = np.random.default_rng([self.s.seed, step])
        recs = np.sort(rng.choice(self.n_rec, self.n_batch_rec, replace=False))
        segs = (recs[:, None] * self.n_seg + np.arange(self.n_seg)[None]).reshape(-1)
        if self.n_batch_seg < segs.size:
            segs = np.sort(rng.choice(segs, self.n_batch_seg, replace=False))
        w = np.zeros(self.n_rec, np.float32)
        w[recs] = 1.0
        return jnp.asarray(segs, jnp.int32), jnp.asarray(w, self.train.q_ref.dtype)

    def evaluate(self, theta, data: TuneData):
        """Exact per-recording RMSE (deg, (R, 3)), the loss value used for selection, starts."""
        starts, sq, n = self._exact(theta, data)
        r = rmse_from_sums(sq, n)
        return r, float(np.mean(recording_values(r, self.spec))), starts

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, path, step, theta, opt_state, starts, best, history):
        arrays = {}
        for tag, tree in (("theta", theta), ("opt", opt_state), ("starts", starts), ("best", best["theta"])):
            for i, a in enumerate(_flat(tree)):
                arrays[f"{tag}_{i}"] = a
        meta = {"step": step, "best_step": best["step"], "best_sel": best["sel"], "bad": best["bad"],
                "history": history, "free": list(self.free.filter), "calib_free": list(self.free.calib)}
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, **arrays)

    def load_checkpoint(self, path, theta, opt_state, starts):
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such checkpoint")
        z = np.load(path)
        meta = json.loads(bytes(z["meta"]).decode())
        if meta["free"] != list(self.free.filter) or meta["calib_free"] != list(self.free.calib):
            raise ValueError(f"{path}: checkpoint was made with other free parameters ({', '.join(meta['free'])})")

        def get(tag, template):
            n = len(jax.tree.leaves(template))
            return _unflat(template, [z[f"{tag}_{i}"] for i in range(n)])

        best = {"theta": get("best", theta), "step": meta["best_step"], "sel": meta["best_sel"], "bad": meta["bad"]}
        return meta["step"], get("theta", theta), get("opt", opt_state), get("starts", starts), best, meta["history"]

    # ------------------------------------------------------------------ loop
    def fit(self, checkpoint: str | Path | None = None, resume: str | Path | None = None, progress=None,
            stop_at: int | None = None) -> TrainResult:
        """Run the loop; ``stop_at`` ends after that many steps (as if interrupted), for tests."""
        s = self.s
        t0 = time.time()
        theta = self.theta0()
        opt_state = self.opt.init(theta)
        r_tr, sel_tr, starts = self.evaluate(theta, self.train)
        best = {"theta": theta, "step": 0, "sel": float("inf"), "bad": 0}
        history: list = []
        step0 = 0
        if resume is not None:
            step0, theta, opt_state, starts, best, history = self.load_checkpoint(resume, theta, opt_state, starts)
        else:
            best, history = self._record(0, theta, r_tr, sel_tr, float("nan"), best, history)
        n_filter = 1.0
        bar = progress(total=s.steps, initial=step0) if progress else None
        stopped = False
        step = step0
        per_step_cost = 3.0 * self.n_batch_seg / (self.n_rec * self.n_seg)  # fwd + bwd + recompute
        for step in range(step0 + 1, s.steps + 1):
            idx, w = self.batch(step)
            theta, opt_state, starts, loss, gnorm = self._train_step(theta, opt_state, idx, starts, w)
            n_filter += per_step_cost
            loss = float(loss)
            if not np.isfinite(loss):
                raise FloatingPointError(f"tuning loss became {loss} at step {step}; lower [optimizer] lr or clip")
            last = step == s.steps
            if step % s.eval_every == 0 or last:
                r_tr, sel_tr, starts = self.evaluate(theta, self.train)  # exact, refreshes warm starts
                n_filter += 1.0
                best, history = self._record(step, theta, r_tr, sel_tr, loss, best, history)
                if best["bad"] >= s.patience:
                    stopped = True
            if bar is not None:
                h = history[-1]
                bar.set_postfix(loss=f"{loss:.4g}", train=f"{h['train_rmse'][self.comp]:.3f}",
                                val=("-" if h["val_rmse"] is None else f"{h['val_rmse'][self.comp]:.3f}"))
                bar.update(1)
            if checkpoint is not None and (step % s.checkpoint_every == 0 or last or stopped):
                self.save_checkpoint(checkpoint, step, theta, opt_state, starts, best, history)
            if stopped or (stop_at is not None and step >= stop_at):
                break
        if bar is not None:
            bar.close()
        return TrainResult(theta=best["theta"], final_theta=theta, history=history, best_step=best["step"], steps_done=step,
                           stopped_early=stopped, seconds=time.time() - t0, n_evals_filter=int(round(n_filter)))

    def _record(self, step, theta, r_tr, sel_tr, loss, best, history):
        if self.val is not None and self.val.n:
            r_va, sel_va, _ = self.evaluate(theta, self.val)
            sel, val_rmse = sel_va, [float(x) for x in r_va.mean(0)]
        else:
            sel, val_rmse = sel_tr, None
        p, _ = self.params_of(theta)
        history.append({"step": step, "loss": loss, "train_rmse": [float(x) for x in r_tr.mean(0)],
                        "val_rmse": val_rmse, "sel": sel,
                        "params": {n: float(np.asarray(p.value(n))) for n in self.free.filter}})
        if sel < best["sel"] - 1e-9:
            best = {"theta": theta, "step": step, "sel": sel, "bad": 0}
        else:
            best = dict(best, bad=best["bad"] + 1)
        return best, history
