"""The training loop behind `shadowmap train` (settings in `config.TrainConfig`).

CPU or GPU (mixed precision on GPU), DDP when launched by `torchrun`, state-dict
checkpoints written atomically every epoch, resume, the config recorded with
the run, per-epoch seeds (so a resumed run repeats an uninterrupted one), a
CSV log of every loss and metric, early stopping on the validation metric.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import Dataset, DistributedSampler, RandomSampler

from shadowmap import progress
from shadowmap.progress import progress_bar

from .config import TrainConfig, stored_config
from .data import batch_to, check_data, joint_space_of, make_loader, open_split
from .joints import JointSpace
from .models import branch_config
from .runs import (
    BEST,
    CONFIG_FILE,
    DONE_FILE,
    LAST,
    LOG_FILE,
    append_log,
    build_model,
    format_row,
    init_weights,
    load_checkpoint,
    run_started,
    save_atomic,
    truncate_log,
    write_config,
)
from .teacher import AUTO_TEACHER, attach_teacher, teacher_path, uses_teacher
from .variants import SINGLE_ROBOT


def _setup_distributed(cfg: TrainConfig) -> tuple[torch.device, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if cfg.device == "auto":
        kind = "cuda" if torch.cuda.is_available() else "cpu"
    else:
        kind = torch.device(cfg.device).type
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if kind == "cuda" else "gloo")
    rank = dist.get_rank() if dist.is_initialized() else 0
    if kind == "cuda":
        local = int(os.environ.get("LOCAL_RANK", "0"))
        device = (
            torch.device("cuda", local)
            if cfg.device in ("auto", "cuda")
            else torch.device(cfg.device)
        )
        torch.cuda.set_device(device)
    else:
        device = torch.device(cfg.device if cfg.device != "auto" else "cpu")
    return device, rank, world


def _cpu_has_bf16() -> bool:
    try:  # native bf16 (AVX512-BF16 / AMX): about 1.5-2x faster training than fp32, same accuracy
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def _amp_dtype(cfg: TrainConfig, device: torch.device) -> torch.dtype | None:
    if cfg.amp == "off":
        return None
    if cfg.amp == "auto" and device.type != "cuda":
        return torch.bfloat16 if device.type == "cpu" and _cpu_has_bf16() else None
    if cfg.amp == "fp16" or (cfg.amp == "auto" and not torch.cuda.is_bf16_supported()):
        return torch.float16
    return torch.bfloat16


class Trainer:
    """Generic over model families (`family.Family`): the model names its inputs and losses."""

    def __init__(
        self,
        cfg: TrainConfig,
        train_set: Dataset,
        val_set: Dataset,
        space: JointSpace,
        resuming: bool = False,
    ) -> None:
        cfg.validate()
        self.cfg, self.space = cfg, space
        self.device, self.rank, self.world = _setup_distributed(cfg)
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        torch.manual_seed(cfg.seed)  # identical initial weights on every rank
        teacher = uses_teacher(cfg)
        self.model = build_model(cfg.variant, cfg.model, space, frozen_teacher=bool(cfg.teacher))
        if cfg.init and not resuming:  # resuming: last.pt holds the fine-tuned weights
            init_weights(self.model, cfg.init, cfg.variant, space, estimator_only=bool(cfg.freeze))
        if cfg.freeze:
            self.model.freeze(cfg.freeze)
        if teacher:  # resuming: last.pt holds the teacher's weights already
            if resuming:
                self.model.freeze_robot()
            else:
                attach_teacher(self.model, teacher_path(cfg), space, whole=cfg.teacher_init)
        self.model.to(self.device)
        if cfg.channels_last:
            self.model.to(memory_format=torch.channels_last)
        self.disc = self.model.make_critic()
        if self.disc is not None:
            self.disc.to(self.device)
        self.opt = torch.optim.Adam(
            [p for p in self.model.parameters() if p.requires_grad],
            lr=cfg.lr,
            weight_decay=cfg.weight_decay,
        )
        self.disc_opt = (
            torch.optim.Adam(self.disc.parameters(), lr=cfg.lr) if self.disc is not None else None
        )
        if cfg.cache_passes:
            if self.world > 1:
                raise ValueError("cache_passes runs in one process (no torchrun)")
            train_set = self.model.cache(train_set, cfg.cache_passes, cfg.seed)
            val_set = self.model.cache(val_set, 1)
        self.train_set, self.val_set = train_set, val_set
        self.sched = self._schedule()
        self.amp = _amp_dtype(cfg, self.device)
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp == torch.float16)
        self.net: nn.Module = self.model
        self.disc_net = self.disc
        if self.world > 1:
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.net = nn.parallel.DistributedDataParallel(self.model, device_ids=ids)
            if self.disc is not None:
                self.disc_net = nn.parallel.DistributedDataParallel(self.disc, device_ids=ids)
        self.out = Path(cfg.out)
        self.start_epoch, self.best, self.bad_epochs = 0, math.inf, 0
        self.keys = list(getattr(train_set, "keys", self.model.input_keys))
        self.stop_reason = "all epochs done"

    def _drop_last(self) -> bool:
        # BatchNorm needs more than one sample: drop a ragged last batch when there are others
        return len(self.train_set) >= 2 * self.cfg.batch_size * self.world

    def _steps_per_epoch(self) -> int:
        cfg = self.cfg
        per_rank = len(self.train_set) // self.world
        full = per_rank // cfg.batch_size if self._drop_last() else -(-per_rank // cfg.batch_size)
        return min(full, cfg.max_train_batches or full)

    def _schedule(self) -> torch.optim.lr_scheduler.LRScheduler:
        """StepLR stepped per epoch, or a per-batch cosine that reaches 0 at the last epoch.

        The cosine's length is `epochs`, so a run stopped early by `max_minutes`
        ends before the annealing does: set `epochs` to what the budget holds.
        """
        cfg = self.cfg
        if cfg.lr_schedule == "step":
            return torch.optim.lr_scheduler.StepLR(
                self.opt, step_size=max(cfg.lr_step, 1), gamma=cfg.lr_gamma if cfg.lr_step else 1.0
            )
        total = cfg.epochs * self._steps_per_epoch()
        warm = min(int(cfg.warmup_epochs * self._steps_per_epoch()), total // 2)

        def factor(step: int) -> float:
            if step < warm:
                return 0.1 + 0.9 * step / warm
            t = min((step - warm) / max(total - warm, 1), 1.0)
            return 0.5 * (1.0 + math.cos(math.pi * t))

        return torch.optim.lr_scheduler.LambdaLR(self.opt, factor)

    # -- one optimisation step ---------------------------------------------------------
    def _step(self, b: dict[str, torch.Tensor]) -> dict[str, float]:
        with torch.autocast(
            self.device.type, dtype=self.amp or torch.float32, enabled=self.amp is not None
        ):
            terms = self.model.loss(self.model.run(self.net, b), b, critic=self.disc)
            total = sum(terms.values())
        self.opt.zero_grad(set_to_none=True)
        self.scaler.scale(total).backward()
        self.scaler.step(self.opt)
        logs = {k: float(v.detach()) for k, v in terms.items()}
        if self.disc is not None:
            self.disc_opt.zero_grad(set_to_none=True)
            with torch.autocast(
                self.device.type, dtype=self.amp or torch.float32, enabled=self.amp is not None
            ):
                critic = self.model.critic_loss(self.disc_net)
            self.scaler.scale(critic).backward()
            self.scaler.step(self.disc_opt)
            logs["critic"] = float(critic.detach())
        self.scaler.update()
        logs["total"] = float(total.detach())
        if not math.isfinite(logs["total"]):
            raise FloatingPointError(
                f"training loss became {logs['total']} (terms {logs}); lower the learning rate"
            )
        return logs

    # -- validation ---------------------------------------------------------------------
    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        self.model.eval()
        loader = make_loader(self.val_set, 256, workers=self.cfg.workers)
        preds, trues = [], []
        for raw in loader:
            p, t = self.model.predict(batch_to(raw, self.device, self.keys, self.cfg.channels_last))
            preds.append(p.float().cpu())
            trues.append(t.float().cpu())
        self.model.train()
        return self.model.val_metrics(torch.cat(preds).numpy(), torch.cat(trues).numpy())

    # -- checkpoints --------------------------------------------------------------------
    def _state(self, epoch: int, metrics: dict[str, float]) -> dict[str, Any]:
        return {
            "epoch": epoch,
            "config": self.cfg.to_dict(),
            "joint_space": self.space.to_dict(),
            "branch": branch_config(self.cfg.model.size).to_dict(),
            "model": self.model.state_dict(),
            "metrics": metrics,
        }

    def save(self, epoch: int, metrics: dict[str, float], improved: bool) -> None:
        state = self._state(epoch, metrics)
        if improved:
            save_atomic(state, self.out / BEST)
        state.update(
            opt=self.opt.state_dict(),
            sched=self.sched.state_dict(),
            scaler=self.scaler.state_dict(),
            best=self.best,
            bad_epochs=self.bad_epochs,
        )
        if self.disc is not None:
            state.update(disc=self.disc.state_dict(), disc_opt=self.disc_opt.state_dict())
        save_atomic(state, self.out / LAST)

    def resume(self) -> None:
        ck = load_checkpoint(self.out / LAST)
        self.model.load_state_dict(ck["model"])
        self.opt.load_state_dict(ck["opt"])
        self.sched.load_state_dict(ck["sched"])
        self.scaler.load_state_dict(ck["scaler"])
        if self.disc is not None:
            self.disc.load_state_dict(ck["disc"])
            self.disc_opt.load_state_dict(ck["disc_opt"])
        self.start_epoch, self.best, self.bad_epochs = ck["epoch"] + 1, ck["best"], ck["bad_epochs"]
        truncate_log(self.out / LOG_FILE, ck["epoch"])

    # -- the loop -----------------------------------------------------------------------
    def fit(self) -> dict[str, float]:
        cfg, main = self.cfg, self.rank == 0
        t0, last = time.monotonic(), {}
        self.model.train()
        for epoch in range(self.start_epoch, cfg.epochs):
            g = torch.Generator().manual_seed(cfg.seed * 100003 + epoch)
            torch.manual_seed(cfg.seed * 100003 + epoch)
            if self.world > 1:
                sampler = DistributedSampler(self.train_set, seed=cfg.seed + epoch)
            else:
                sampler = RandomSampler(self.train_set, generator=g)
            loader = make_loader(
                self.train_set,
                cfg.batch_size,
                sampler,
                cfg.workers,
                drop_last=self._drop_last(),
                pin_memory=self.device.type == "cuda",
                generator=g,
            )
            n_batches = min(len(loader), cfg.max_train_batches or len(loader))
            sums: dict[str, float] = {}
            te, seen = time.monotonic(), 0
            bar = progress_bar(
                total=n_batches,
                desc=f"epoch {epoch + 1}/{cfg.epochs}",
                disable=not main,
                leave=False,
            )
            for i, raw in enumerate(loader):
                if i >= n_batches:
                    break
                logs = self._step(batch_to(raw, self.device, self.keys, cfg.channels_last))
                seen += len(raw[self.keys[0]]) * self.world
                for k, v in logs.items():
                    sums[k] = sums.get(k, 0.0) + v
                if cfg.lr_schedule == "cosine":
                    self.sched.step()
                bar.update(1)
                bar.set_postfix(loss=f"{logs['total']:.4f}")
            bar.close()
            if cfg.lr_schedule == "step":
                self.sched.step()
            row: dict[str, Any] = {"epoch": epoch, "lr": self.opt.param_groups[0]["lr"]}
            row.update({f"train_{k}": v / max(n_batches, 1) for k, v in sums.items()})
            row["samples_per_s"] = seen / max(time.monotonic() - te, 1e-9)
            stop = torch.zeros(1)
            if main:
                metrics = self.validate()
                score = metrics.pop("score")
                improved = score < self.best
                self.best, self.bad_epochs = (
                    (score, 0) if improved else (self.best, self.bad_epochs + 1)
                )
                row.update(metrics)
                row["elapsed_s"] = time.monotonic() - t0
                append_log(self.out / LOG_FILE, row)
                self.save(epoch, {k: float(v) for k, v in row.items()}, improved)
                progress.write(format_row(row))
                out_of_time = cfg.max_minutes > 0 and row["elapsed_s"] > 60 * cfg.max_minutes
                if (cfg.patience and self.bad_epochs >= cfg.patience) or out_of_time:
                    stop[0] = 1
                    self.stop_reason = (
                        "time budget spent"
                        if out_of_time
                        else f"no improvement for {self.bad_epochs} epochs"
                    )
                    progress.write(f"stopping after epoch {epoch + 1}: {self.stop_reason}")
                last = row
            if self.world > 1:
                dist.broadcast(stop, 0)
            if stop.item():
                break
        return last


def train(cfg: TrainConfig, resume: bool = False, hand: Any = None) -> dict[str, float]:
    """Train one run into `cfg.out` (its "auto" teacher first); returns the last epoch's log row."""
    cfg.validate()
    check_data(cfg.data)  # before the teacher's message and folders
    out = Path(cfg.out)
    try:
        if uses_teacher(cfg) and cfg.teacher == AUTO_TEACHER:
            if not resume:
                _refuse_existing(out)
            elif not (out / CONFIG_FILE).is_file() and not run_started(out):
                stored_config(out)  # nothing to resume: raises, naming the missing file
            _train_auto_teacher(cfg, resume, hand)
            if resume and not (out / LAST).is_file() and not (out / CONFIG_FILE).is_file():
                resume = False  # stopped while the teacher trained: the student starts now
        return _train(cfg, resume, hand)
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()


def _train_auto_teacher(cfg: TrainConfig, resume: bool, hand: Any) -> None:
    """The "auto" teacher: a single-robot run in OUT/teacher, reused once it is done."""
    tdir = teacher_path(cfg)
    if not (tdir / DONE_FILE).is_file():
        tcfg = dataclasses.replace(
            cfg,
            variant=SINGLE_ROBOT,
            out=str(tdir),
            epochs=cfg.teacher_epochs,
            teacher="",
            model=dataclasses.replace(cfg.model, align=False, keypoint_weight=0.0),
            patience=0,
            max_minutes=0.0,
            name=f"{cfg.name}-teacher" if cfg.name else "",
        )
        if int(os.environ.get("RANK", "0")) == 0:
            print(f"training the teacher (single-robot, {tcfg.epochs} epochs) into {tdir}")
        _train(tcfg, resume and (tdir / LAST).is_file(), hand)
    if dist.is_initialized():
        dist.barrier()  # rank 0 wrote the teacher; every rank loads it


def _refuse_existing(out: Path) -> None:
    if (out / LAST).exists() or (out / CONFIG_FILE).exists():
        raise FileExistsError(
            f"{out} already holds a run; pass --resume to continue it or choose another --out"
        )


def _train(cfg: TrainConfig, resume: bool, hand: Any) -> dict[str, float]:
    out = Path(cfg.out)
    if resume:
        stored = TrainConfig.from_dict(stored_config(out), legacy=True).flat()
        changed = {
            k
            for k, v in cfg.flat().items()
            if stored.get(k) != v and k not in TrainConfig.RESUMABLE
        }
        if cfg.lr_schedule == "cosine" and stored.get("epochs") != cfg.epochs:
            changed.add("epochs")  # the cosine's length: a new one would restart the annealing
        if changed:
            raise ValueError(
                f"--resume with settings that differ from {out / CONFIG_FILE}: {sorted(changed)}"
            )
        if not (out / LAST).is_file():
            raise FileNotFoundError(f"--resume: no {LAST} in {out}")
        (out / DONE_FILE).unlink(missing_ok=True)
    else:
        _refuse_existing(out)
    train_set = open_split(cfg.data, "train", train=True, hand=hand)
    val_set = open_split(cfg.data, "val", train=False, hand=hand)
    space = joint_space_of(train_set, hand)
    trainer = Trainer(cfg, train_set, val_set, space, resuming=resume)
    if trainer.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        write_config(out, cfg.to_dict())
    if resume:
        trainer.resume()
    last = trainer.fit()
    if trainer.rank == 0:
        (out / DONE_FILE).write_text(
            json.dumps({"reason": trainer.stop_reason, "last": last}, indent=1) + "\n"
        )
    return last
