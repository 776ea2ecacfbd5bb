"""The trainer's options: one dataclass, read by `stlkit.learning.train` and by `stlkit train`.

Kept apart from the trainer, which imports torch, so that `stlkit train --help` answers at once
and builds its options from these fields: their defaults, types and help.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from stlkit.errors import UsageError
from stlkit.learning.rewards import TARGETS, VIOLATION_TARGETS

#: What a state's value backs up (see `backup`).
BACKUPS = ("policy", "best")


def opt(default, help: str):
    """A field with its help text for the command line."""
    return field(default=default, metadata={"help": help})


@dataclass
class Args:
    rule: str = opt("R_I6", 'the rule whose robustness is the reward (R_G1, R_I6, R_I2, or any rule of the rule files)')
    target: str = opt("robustness", "what the critic learns: 'robustness' (the rule's robustness and the progression), "
                                    "'violation' (the rule's violation alone, max(0, -rho)) or 'boolean' (-1 per "
                                    "step the rule is broken)")
    backup: str = opt("policy", "what a state's value backs up: 'policy' (the returns of the planner that drives, by "
                                "TD(lambda)) or 'best' (the best of the planner's candidates at each planning instant, "
                                "for the violation and boolean targets)")
    steps: int = opt(20000, 'environment steps of 0.1 s to train for, rounded up to whole rollouts')
    out: Path = opt(Path("runs/critic"), 'the run folder')
    seed: int = opt(0, "seed of the critic's initial weights, the generated traffic, the episodes and the minibatches")
    resume: bool = opt(False, 'continue the run in the run folder from its last checkpoint')
    scenarios: Path | None = opt(None, 'a folder of highD recordings to drive in; default: generated traffic')
    rules: Path | None = opt(None, 'a rule file (or folder) that holds the rule; default: the built-in rules')
    threads: int = opt(1, 'torch threads')
    rollout: int = opt(256, 'environment steps per update')
    epochs: int = opt(8, 'passes over a rollout per update')
    batch_size: int = opt(32, 'states per minibatch')
    lr: float = opt(5e-4, 'Adam learning rate')
    weight_decay: float = opt(1e-3, 'Adam weight decay')
    gamma: float = opt(0.99, 'discount per 0.1 s step')
    lam: float = opt(0.95, 'GAE λ of the TD(λ) targets')
    max_grad_norm: float = opt(0.5, 'gradient norm clip')
    value_weight: float = opt(0.1, "weight w of the critic's cost -w·V in the planner that drives")
    value_scale: float | None = opt(None, "the critic's output scale, that of the returns; default: the target's "
                                          "(100 for robustness, 10 for violation and boolean)")
    checkpoint_every: int = opt(8, 'updates between checkpoints (each ends the episode in progress)')
    level: int = opt(1, 'sampling level of the planner')
    horizon: float = opt(2.0, "[s] the driving planner's horizon, a multiple of 0.1")
    rulebook: bool = opt(False, 'the driving planner chooses by the rule book first, then by cost')
    teacher_horizon: float = opt(0.0, "[s] when > 0: each episode is rolled in by the driving planner for a random "
                                      "0 to --roll-in s, then driven on by the rule-book planner with this horizon, "
                                      "and the critic learns from that part only: the value of a state is what a "
                                      "far-sighted driver can still make of it")
    roll_in: float = opt(12.0, '[s] the longest roll-in of an episode with --teacher-horizon')
    explore: float = opt(0.0, "share of planning cycles in which the ego follows a random valid candidate instead "
                              "of the planner's choice, so that the critic also sees what the planner would not do")
    time_limit: float = opt(40.0, '[s] episode time limit')

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.scenarios = None if self.scenarios is None else Path(self.scenarios)
        self.rules = None if self.rules is None else Path(self.rules)
        positive = {"steps": self.steps, "threads": self.threads, "rollout": self.rollout, "epochs": self.epochs,
                    "batch_size": self.batch_size, "checkpoint_every": self.checkpoint_every}
        for name, value in positive.items():
            if not (isinstance(value, int) and value >= 1):
                raise UsageError(f"--{name.replace('_', '-')} must be a positive integer, got {value!r}")
        checks = [("seed", isinstance(self.seed, int) and self.seed >= 0, "a non-negative integer"),
                  ("lr", self.lr > 0, "positive"), ("weight_decay", self.weight_decay >= 0, "non-negative"),
                  ("gamma", 0 < self.gamma <= 1, "in (0, 1]"), ("lam", 0 <= self.lam <= 1, "in [0, 1]"),
                  ("max_grad_norm", self.max_grad_norm > 0, "positive"),
                  ("value_weight", self.value_weight >= 0, "non-negative"),
                  ("value_scale", self.value_scale is None or self.value_scale > 0, "positive"),
                  ("level", self.level in (0, 1, 2, 3), "0-3"),
                  ("horizon", 2.0 <= self.horizon <= 10.0 and abs(self.horizon * 10 - round(self.horizon * 10)) < 1e-6,
                   "a multiple of 0.1 in [2, 10] (the critic values states up to 2 s along a candidate)"),
                  ("time_limit", self.time_limit > 0, "positive"),
                  ("explore", 0.0 <= self.explore <= 1.0, "in [0, 1]"),
                  ("teacher_horizon", self.teacher_horizon == 0 or (
                      2.0 <= self.teacher_horizon <= 10.0
                      and abs(self.teacher_horizon * 10 - round(self.teacher_horizon * 10)) < 1e-6),
                   "0 or a multiple of 0.1 in [2, 10]"),
                  ("roll_in", self.roll_in >= 0, "non-negative"),
                  ("target", self.target in TARGETS, " or ".join(map(repr, TARGETS))),
                  ("backup", self.backup in BACKUPS, " or ".join(map(repr, BACKUPS)))]
        for name, ok, what in checks:
            if not ok:
                raise UsageError(f"--{name.replace('_', '-')} must be {what}, got {getattr(self, name)!r}")
        if self.backup == "best" and self.target not in VIOLATION_TARGETS:
            raise UsageError("--backup best needs a target that pays only violations (--target boolean or violation): "
                             "the best continuation of a reward that pays progress is the fastest candidate")
        if self.backup == "best" and self.teacher_horizon:
            raise UsageError("--backup best learns the best of the candidates; it takes no --teacher-horizon")
        if self.value_scale is None:
            self.value_scale = TARGETS[self.target]
        if self.scenarios is not None and not self.scenarios.is_dir():
            raise UsageError(f"--scenarios {self.scenarios}: not a folder of recordings")

        from stlkit.traffic.rulefiles import load_rules

        rules = sorted(load_rules(self.rules).rules)
        if self.rule not in rules:
            raise UsageError(f"--rule {self.rule!r} is not a rule; the rules are {', '.join(rules)}")
