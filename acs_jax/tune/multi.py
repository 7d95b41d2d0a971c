"""One parameter vector tuned on several groups of recordings at once (corpus tuning).

Each **part** ``p`` (recordings of one sample rate: :class:`acs_jax.tune.corpus.CorpusPart`)
has its own padded :class:`~acs_jax.tune.objective.TuneData`, its own correction schedule
(``FilterConfig.for_rate``: the schedule is set in Hz, so the samples per correction differ
between rates) and its own window length. The parameters θ (the free raw values,
:class:`~acs_jax.tune.free.FreeSet`) are shared. The loss of a step is the weighted mean of
the parts' mini-batch losses plus the pull towards the prior θ₀ (the start values)::

    L(θ) = Σ_p w_p L_p(θ) / Σ_p w_p  +  λ Σ_i (θ_i − θ₀,i)²

(with ``relative=True`` each ``L_p`` is divided by its exact value at θ₀, so the data term is
a weighted mean of relative changes and a part with large errors does not outweigh the rest),
where ``L_p`` is :func:`acs_jax.tune.segments.segment_loss` on part ``p``'s windows of that
step (warm-started, truncated back-propagation: see :mod:`acs_jax.tune.segments`). Its
gradient is the same weighted mean of the parts' gradients, each computed by one jitted
``value_and_grad`` per part (compiled once per part shape and schedule, shared between
folds), then clipped and applied by Adam (:func:`acs_jax.tune.train._optimizer`).

Every ``eval_every`` steps the exact per-recording RMSE of every part's training and
validation recordings is computed (:meth:`acs_jax.tune.train.Trainer.evaluate`, a full
sequential pass that also refreshes the warm starts). The selection value is the weighted
mean of the parts' validation losses (parts without validation recordings count with their
training loss only if no part has validation); the best θ by it is kept, and training stops
after ``patience`` evaluations without improvement (early stopping on validation).

With ``reduce="worst"`` the selection value is the *worst* part's relative validation change
``max_p rel_p`` (θ₀ scores 1), and with ``margin = z > 0`` each part's change counts ``z``
standard errors worse, ``max_p (rel_p + z SE_p)``, ``SE_p`` the standard error of the ratio
``rel_p = mean_k s_k / mean_k s0_k`` over the part's K validation recordings
(``std(s_k − rel_p s0_k) / (√K mean s0_k)``). A step is then kept only if every part gains
by more than its own recording-to-recording noise: with ``z = 1`` the one-standard-error
rule of model selection (Breiman et al. 1984; Hastie, Tibshirani & Friedman, *The Elements
of Statistical Learning*, §7.10), which prefers the simpler model, here the prior, unless the
evidence is clear.

Each part is held by an ordinary :class:`~acs_jax.tune.train.Trainer` (its batches, windows,
warm starts and exact evaluation are reused as they are); only the step differs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import partial
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from acs_jax.filter.config import FilterConfig
from acs_jax.tune.free import FreeSet
from acs_jax.tune.losses import LossSpec
from acs_jax.tune.objective import make_data
from acs_jax.tune.segments import advance_starts, segment_loss
from acs_jax.tune.train import Trainer, TrainResult, TrainSettings, _optimizer, prior_penalty, recording_values

__all__ = ["PartData", "CorpusTrainer", "part_data"]


@dataclass
class PartData:
    """One part as the trainer needs it: name, recordings as TuneData, resolved config."""

    name: str
    train: object  # TuneData
    val: object | None  # TuneData or None
    config: FilterConfig  # resolved for the part's rate (samples_per_correction known)
    seg_len: int
    weight: float = 1.0
    segments_per_step: int = 0  # 0: all windows of the part every step


def part_data(part, base_config: FilterConfig, chunk: int = 64, segments_per_step: int = 0, weight=None) -> PartData:
    """:class:`PartData` of an :class:`acs_jax.tune.corpus.CorpusPart` (padded to a multiple of its window)."""
    recs = [*part.train, *part.val]
    length = max(r.n for r in recs)
    tr = make_data(part.train, part.seg_len, length=length)
    va = make_data(part.val, part.seg_len, length=length) if part.val else None
    cfg = base_config.for_dt(np.concatenate([np.asarray(r.dt) for r in part.train]))
    return PartData(part.name, tr, va, cfg, part.seg_len, part.weight if weight is None else weight, segments_per_step)


@partial(jax.jit, static_argnames=("free", "spec", "config", "chunk"))
def _part_value_grad(theta, idx, starts, w, params, seg, free, spec, config, chunk):
    """Loss of one part's windows ``idx``, its gradient in θ, and the advanced warm starts."""

    def loss_fn(th):
        p, c = free.merge(th, params, None)
        loss, (_, finals) = segment_loss(p, config, c, seg, idx, starts, spec, chunk, w)
        return loss, finals

    (loss, finals), g = jax.value_and_grad(loss_fn, has_aux=True)(theta)
    return loss, g, advance_starts(starts, finals, idx, seg.n_seg)


@partial(jax.jit, static_argnames=("opt", "prior_weight"))
def _apply(theta, opt_state, g, theta0, opt, prior_weight):
    """Add the prior's gradient ``2λ(θ − θ₀)`` to ``g`` and take one clipped Adam step."""
    pg = jax.grad(lambda th: prior_penalty(th, theta0, prior_weight) * 1.0)(theta) if prior_weight else None
    if pg is not None:
        g = jax.tree.map(jnp.add, g, pg)
    upd, opt_state = _optimizer(*opt).update(g, opt_state, theta)
    return optax.apply_updates(theta, upd), opt_state, optax.global_norm(g)


class CorpusTrainer:
    """Fit the free entries of ``params`` on several parts at once (see the module docstring).

    ``settings`` gives the optimiser, ``steps``, ``eval_every``, ``patience``, ``prior_weight``,
    ``chunk``, ``seed`` and ``use_mag``; each part's window length and windows per step come
    from its :class:`PartData`."""

    def __init__(self, params, free: FreeSet, parts: Sequence[PartData], spec: LossSpec, settings: TrainSettings,
                 relative: bool = False, reduce: str = "mean", temperature: float = 0.02, margin: float = 0.0):
        if reduce not in ("mean", "worst"):
            raise ValueError(f"reduce must be 'mean' or 'worst', got {reduce!r}")
        if reduce == "worst" and not relative:
            raise ValueError("reduce='worst' compares relative changes: give relative=True")
        if not temperature > 0:
            raise ValueError(f"temperature must be > 0, got {temperature}")
        if not margin >= 0:
            raise ValueError(f"margin must be >= 0 (standard errors), got {margin}")
        if margin and reduce != "worst":
            raise ValueError("margin applies to reduce='worst' (the worst part's change plus its standard error)")
        self.reduce, self.temperature, self.margin = reduce, float(temperature), float(margin)
        if not parts:
            raise ValueError("no parts to tune on")
        self.base_params, self.free, self.spec, self.s = params, free, spec, settings
        self.parts = list(parts)
        self.trainers = []
        for i, p in enumerate(self.parts):
            s_p = replace(settings, seg_len=p.seg_len, segments_per_step=p.segments_per_step, batch_recordings=0,
                          seed=settings.seed * 1000 + i)
            self.trainers.append(Trainer(params, None, free, p.train, p.val, spec, s_p, config=p.config))
        w = np.array([p.weight for p in self.parts], np.float64)
        if np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"part weights must be >= 0 with a positive sum, got {w}")
        self.weights = w / w.sum()
        # relative=True: every part's loss and selection value are divided by their values at θ₀
        # (set by fit), so a group with large errors (a poor reference) weighs as much as one with small
        self.relative = bool(relative)
        self.scale = np.ones(len(self.parts))
        self.val_scale = np.ones(len(self.parts))
        self.val_rec0 = [None] * len(self.parts)  # each validation recording's value at θ₀ (set_scales)
        self.comp = self.trainers[0].comp
        self._opt_args = (settings.lr, settings.clip, settings.lr_final, settings.steps)
        self.opt = _optimizer(*self._opt_args)

    # ------------------------------------------------------------------ pieces
    def theta0(self):
        return self.free.theta(self.base_params, None)

    def params_of(self, theta):
        return self.free.merge(theta, self.base_params, None)[0]

    def part_loss_grad(self, i: int, theta, idx, starts, w):
        """``(loss, grad, new starts)`` of part ``i`` on windows ``idx`` (recording weights ``w``)."""
        t = self.trainers[i]
        return _part_value_grad(theta, idx, starts, w, self.base_params, t.seg, self.free, self.spec, t.config,
                                self.s.chunk)

    def loss_grad(self, theta, step: int, starts: list):
        """The corpus loss of step ``step`` (data term only, no prior), its gradient, new starts, per-part losses.

        ``reduce="mean"``: ``Σ w_p r_p`` with ``r_p = L_p / L_p(θ₀)`` (or ``L_p`` if not relative).
        ``reduce="worst"``: the smooth maximum ``τ log Σ w_p exp(r_p / τ)`` of the relative
        changes (temperature ``τ``): its gradient ``Σ a_p ∇r_p`` with ``a = softmax(log w + r / τ)``
        weighs the part that gained least (or lost most), so a step that helps one part at the
        cost of another is not taken (group-robust tuning)."""
        losses, grads, new = [], [], []
        for i, t in enumerate(self.trainers):
            idx, w = t.batch(step)
            loss, g, st = self.part_loss_grad(i, theta, idx, starts[i], w)
            losses.append(float(loss))
            grads.append(g)
            new.append(st)
        r = np.asarray(losses) / self.scale
        if self.reduce == "worst":
            z = np.log(self.weights) + r / self.temperature
            e = np.exp(z - z.max())
            a = e / e.sum()
            total = float(self.temperature * (z.max() + np.log(e.sum())))
        else:
            a = self.weights
            total = float(np.sum(a * r))
        coef = a / self.scale
        grad = None
        for c, g in zip(coef, grads):
            g = jax.tree.map(lambda x, c=c: c * x, g)
            grad = g if grad is None else jax.tree.map(jnp.add, grad, g)
        return total, grad, new, losses

    def evaluate(self, theta):
        """Per part: exact (train RMSE (R, 3), train selection value, val RMSE or None, val
        selection value or None) and the refreshed warm starts."""
        rows, starts = [], []
        for t in self.trainers:
            r_tr, sel_tr, st = t.evaluate(theta, t.train)
            if t.val is not None and t.val.n:
                r_va, sel_va, _ = t.evaluate(theta, t.val)
            else:
                r_va, sel_va = None, None
            rows.append((r_tr, sel_tr, r_va, sel_va))
            starts.append(st)
        return rows, starts

    def set_scales(self, rows):
        """Divide each part's loss by its exact training loss at θ₀ and its validation value by
        the validation value at θ₀ (``rows`` of :meth:`evaluate` at θ₀): the corpus loss is then
        ``Σ w_p L_p(θ) / L_p(θ₀)``, a mean of relative changes (1 at the start)."""
        self.scale = np.array([max(float(r[1]), 1e-12) for r in rows])
        if self.spec.reduce == "rmse":  # Trainer.evaluate reports degrees; the step's loss is in radians
            self.scale = np.deg2rad(self.scale)
        self.val_scale = np.array([max(float(r[3]), 1e-12) if r[3] is not None else 1.0 for r in rows])
        # each validation recording's value at θ₀ (the margin's standard error)
        self.val_rec0 = [None if r[2] is None else recording_values(r[2], self.spec) for r in rows]

    def _selection(self, rows) -> tuple[float, float, float | None, float | None]:
        """(selection value, weighted train figure, weighted val figure, the worst part's
        validation change without the margin (None unless ``reduce="worst"`` with validation))
        of an evaluation."""
        c = self.comp
        tr = float(sum(w * r[0][:, c].mean() for w, r in zip(self.weights, rows)))
        has_val = [r[2] is not None for r in rows]
        if any(has_val):
            wv = np.array([w if h else 0.0 for w, h in zip(self.weights, has_val)])
            wv = wv / wv.sum()
            rel = [r[3] / v for r, v in zip(rows, self.val_scale) if r[3] is not None]
            sel = float(sum(w * x for w, x in zip(wv[np.asarray(has_val)], rel)))
            va = float(sum(w * r[2][:, c].mean() for w, r in zip(wv, rows) if r[2] is not None))
        else:
            rel = [r[1] / v for r, v in zip(rows, self.scale)]
            sel = float(sum(w * x for w, x in zip(self.weights, rel)))
            va = None
        worst = None
        if self.reduce == "worst":  # the part that gained least: θ₀ scores 1, a set worse on any part > 1
            sel = float(max(rel))
            if any(has_val):
                worst = sel
                if self.margin:
                    sel = float(max(x + self.margin * se for x, se in zip(rel, self._standard_errors(rows, rel))))
        return sel, tr, va, worst

    def _standard_errors(self, rows, rel) -> list[float]:
        """Per part with validation, the standard error of its relative change ``rel_p`` =
        ``mean(s_k) / mean(s0_k)`` over its K validation recordings (ratio estimator):
        ``std(s_k − rel_p s0_k) / (√K mean(s0_k))``; 0 for K < 2 and at θ₀ (s = s0)."""
        out = []
        vals = [(r, s0) for r, s0 in zip(rows, self.val_rec0) if r[2] is not None]
        for (r, s0), x in zip(vals, rel):
            k = len(r[2])
            if s0 is None or k < 2:
                out.append(0.0)
                continue
            d = recording_values(r[2], self.spec) - x * s0
            out.append(float(np.std(d, ddof=1) / (np.sqrt(k) * max(float(np.mean(s0)), 1e-12))))
        return out

    # ------------------------------------------------------------------ loop
    def fit(self, log=None) -> TrainResult:
        s = self.s
        t0 = time.time()
        theta = theta0 = self.theta0()
        opt_state = self.opt.init(theta)
        rows, starts = self.evaluate(theta)
        if self.relative:
            self.set_scales(rows)
        best = {"theta": theta, "step": 0, "sel": float("inf"), "bad": 0}
        history: list = []
        best = self._record(0, theta, rows, float("nan"), best, history, log)
        stopped = False
        step = 0
        for step in range(1, s.steps + 1):
            loss, g, starts, per = self.loss_grad(theta, step, starts)
            if not np.isfinite(loss):
                raise FloatingPointError(f"corpus loss became {loss} at step {step}; lower lr or clip")
            theta, opt_state, gnorm = _apply(theta, opt_state, g, theta0, self._opt_args, float(s.prior_weight))
            if log is not None:
                log(f"  step {step:3d} loss {loss:.5f} |g| {float(gnorm):.3g} parts "
                    + " ".join(f"{x:.4f}" for x in per))
            if step % s.eval_every == 0 or step == s.steps:
                rows, starts = self.evaluate(theta)
                best = self._record(step, theta, rows, loss, best, history, log)
                if best["bad"] >= s.patience:
                    stopped = True
                    break
        return TrainResult(theta=best["theta"], final_theta=theta, history=history, best_step=best["step"],
                           steps_done=step, stopped_early=stopped, seconds=time.time() - t0)

    def _record(self, step, theta, rows, loss, best, history, log):
        sel, tr, va, worst = self._selection(rows)
        p = self.params_of(theta)
        history.append({
            "step": step, "loss": loss, "sel": sel, "sel_no_margin": worst, "train": tr, "val": va,
            "parts": {pt.name: {"train_rmse": [float(x) for x in r[0].mean(0)],
                                "val_rmse": None if r[2] is None else [float(x) for x in r[2].mean(0)],
                "val_rmse_recordings": None if r[2] is None else [[float(x) for x in row] for row in r[2]]}
                      for pt, r in zip(self.parts, rows)},
            "params": {n: float(np.asarray(p.value(n))) for n in self.free.filter}})
        if log is not None:
            log(f"  eval step {step:3d}: train {tr:.3f}°, val {'-' if va is None else f'{va:.3f}°'}, sel {sel:.5f}")
        if sel < best["sel"] - 1e-9:
            return {"theta": theta, "step": step, "sel": sel, "bad": 0}
        return dict(best, bad=best["bad"] + 1)
