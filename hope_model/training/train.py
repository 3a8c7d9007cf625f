"""hope-train: the training loop of HOPE, readable in one sitting (nanoGPT style).

`prepare` (hope_model.training.prepare) checks the data and builds the model, optimizer, schedule, data streams and
logs, restoring them from RUN/last.pt on --resume. Then the main phase: each step the learning rate is a pure function
of the step, the forward runs under autocast and the loss in float32 outside it, backward, clip, step, log; periodic
validation with the challenge metrics keeps best.pt. Then, with `swa.epochs`, the SWA phase: more epochs at a
constant lower rate, greedy weight averaging on validation (hope_model.training.swa), the average written to swa.pt.

Run directory: RUN/config.json (resolved config), RUN/metrics.jsonl (one JSON object per logging interval — the
means of the loss parts over it, samples/s, steps/s, peak memory (`interval`) — and per eval and SWA event),
RUN/last.pt (+ best.pt on a new best validation score, swa.pt after SWA), all written by `run_state.save_state`.
Distributed runs use torchrun's environment (`distributed`); only rank 0 writes files.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import torch

from occflow_data.torch_adapters import to_device

from . import losses
from .distributed import all_gather, barrier, mean_across_ranks, sync_buffers, weights_sha256
from .prepare import Run, prepare
from .run_state import save_state
from .schedule import lr_at
from .swa import GreedySwa, swapped_weights
from .train_config import TrainConfig


@dataclass
class TrainResult:
    """What a finished (or halted) run left behind."""

    step: int
    last_checkpoint: Path
    best: dict | None
    last_eval: dict | None
    weights_sha256: list[str]


def train(cfg: TrainConfig, halt_after: int | None = None) -> TrainResult:
    """Train (or continue training) a HOPE model as `cfg` says.

    Args:
        cfg: the resolved configuration.
        halt_after: stop after this many optimizer steps of this invocation as if the process were killed (no
            final checkpoint or eval): what a later `resume` has to recover from. For tests and time-boxed jobs.

    Returns:
        The final step, checkpoint path, best and last validation results and the weights' hash per rank.

    Raises:
        SchemaMismatchError: shards of another schema version, or train/val/checkpoint grids that differ.
        NoGroundTruthError: training or validation shards without ground truth (test split).
        ShardError: a dataset directory without a readable metadata.json.
        ValueError: bad options.
    """
    run = prepare(cfg)
    halt_at = None if halt_after is None else run.step + max(1, halt_after)
    cfg, steps = run.cfg, run.steps
    run.model.train()

    for epoch in optimizer_steps(run, until=steps.main):  # the main phase
        log_interval(run, epoch)
        if run.validate and (run.step == steps.main or (cfg.eval_every and run.step % cfg.eval_every == 0)):
            score = evaluate(run)
            if score is not None and (run.best is None or score > run.best["score"]):
                run.best = {"metric": cfg.best_metric, "score": score, "step": run.step}
                save_state(run.dir / "best.pt", run.saver, run.step, run.best, run.swa)
            if run.step == steps.main and cfg.swa.epochs and run.swa is None:  # the average starts here
                run.swa = GreedySwa(run.model.state_dict(), score)
                run.metrics_log.write({"step": run.step, "event": "swa_start", "score": score})
        save_if_due(run)
        if run.step == halt_at:
            return result(run)

    for epoch in optimizer_steps(run, until=steps.total):  # the SWA phase (no steps without swa.epochs)
        log_interval(run, epoch)
        if run.validate and cfg.eval_every and run.step % cfg.eval_every == 0:
            evaluate(run)
        if run.swa is not None and ((run.step - steps.main) % steps.swa_every == 0 or run.step == steps.total):
            candidate = run.swa.candidate(run.model.state_dict())
            with swapped_weights(run.model, candidate):
                score = run.validate()[cfg.best_metric]
            accepted = run.swa.offer(candidate, score)
            run.metrics_log.write({"step": run.step, "event": "swa_snapshot", "score": score, "accepted": accepted,
                                   "count": run.swa.count, "best": run.swa.best})
        save_if_due(run)
        if run.step == halt_at:
            return result(run)

    if run.swa is not None:
        save_state(run.dir / "swa.pt", run.saver, run.step, run.best, run.swa, averaged=True)
    barrier(run.dist)
    out = result(run)
    run.metrics_log.write({"step": run.step, "event": "done", "weights_sha256": out.weights_sha256, "best": run.best})
    return out


def optimizer_steps(run: Run, until: int) -> Iterator[int]:
    """Train from `run.step` up to step `until`, one optimizer step per batch; yields each step's epoch after it."""
    while run.step < until:
        epoch, start_batch = divmod(run.step, run.steps.per_epoch)
        for batch in run.batches(epoch, start_batch):
            run.lr = lr = lr_at(run.step, run.schedule)
            for group in run.optimizer.param_groups:
                group["lr"] = lr
            run.samples_log.write({"step": run.step, "epoch": epoch, "batch": batch["_batch_index"],
                                   "scenario_id": batch["scenario_id"]})
            batch = to_device(batch, run.dist.device)
            if run.channels_last:
                batch["input_2d"] = batch["input_2d"].contiguous(memory_format=torch.channels_last)
            with run.autocast():
                outputs = run.train_model(batch)
            loss, parts = losses.hope_loss(outputs, batch, run.hope_cfg)  # float32, outside autocast
            run.scaler.scale(loss).backward()
            if run.cfg.optim.grad_clip > 0:
                run.scaler.unscale_(run.optimizer)
                torch.nn.utils.clip_grad_norm_(run.model.parameters(), run.cfg.optim.grad_clip)
            run.scaler.step(run.optimizer)
            run.scaler.update()
            run.optimizer.zero_grad(set_to_none=True)
            run.step += 1
            run.interval.add(parts)
            run.bar.update(1)
            yield epoch
            if run.step >= until:
                return


def log_interval(run: Run, epoch: int) -> None:
    """A metrics.jsonl line with the interval's means every `log_every` steps and at the last step."""
    if run.step % run.cfg.log_every == 0 or run.step == run.steps.total:
        record = {"step": run.step, "epoch": epoch, **run.interval.flush(lambda m: mean_across_ranks(m, run.dist)),
                  "lr": run.lr}
        run.metrics_log.write(record)
        run.bar.set_postfix(loss=f"{record['loss']:.4g}", lr=f"{run.lr:.2e}")


def evaluate(run: Run) -> float | None:
    """Validate, log the result and return its `best_metric` score."""
    run.last_eval = run.validate()
    run.metrics_log.write({"step": run.step, "event": "eval", **run.last_eval})
    return run.last_eval.get(run.cfg.best_metric)


def save_if_due(run: Run) -> None:
    """last.pt every `ckpt_every` steps, at the end of the main phase and at the last step."""
    if run.step % run.cfg.ckpt_every == 0 or run.step in (run.steps.main, run.steps.total):
        save_state(run.last_checkpoint, run.saver, run.step, run.best, run.swa)


def result(run: Run) -> TrainResult:
    """The run's TrainResult, every rank's buffers rank 0's first (they enter the weights hash)."""
    run.bar.close()
    sync_buffers(run.model, run.dist)
    return TrainResult(run.step, run.last_checkpoint, run.best, run.last_eval,
                       all_gather(weights_sha256(run.model), run.dist))
