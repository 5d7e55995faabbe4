"""The records an analysis returns: the chain's images and steps, the sweeps'
curves and the `Analysis` itself (what the pages, the terminal and results.json read)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scenes import Frame, Scene

from . import metrics as M
from .metrics import ERROR
from .plan import Plan


@dataclass
class ChainImage:
    key: str
    label: str
    rgb: np.ndarray  # (H, W, 3) linear
    error: float = math.nan  # ERROR against the full reference
    side: dict = field(default_factory=dict)  # CHAIN_METRICS against the full reference
    var: np.ndarray | None = None  # per-pixel variance of a Monte Carlo image; None: deterministic
    spp: int | None = None  # samples of a Monte Carlo image


@dataclass
class Step:
    key: str
    cause: str
    detail: str
    before: str
    after: str
    diff: np.ndarray  # after − before, linear (H, W, 3)
    change: dict  # ERROR between before and after: the size of this step alone
    delta: float  # error(after) − error(before), against the full reference
    noise: float = math.nan  # standard deviation of `delta` from the Monte Carlo images' noise
    resolved: bool = True  # |delta| > RESOLVED · noise

    @property
    def verdict(self) -> str:
        if self.resolved:
            return ""
        if self.delta == 0.0 and self.noise == 0.0:
            return "no change: the step changes no pixel that is measured"
        return f"not resolved by this reference (±{format_noise(self.noise)})"


def format_noise(v: float) -> str:
    """A step's noise: four decimals like the errors, or two significant digits below them."""
    if v is None or not math.isfinite(v):
        return "—"
    return f"{v:.4f}" if v == 0.0 or v >= 5e-5 else f"{v:.1e}"


@dataclass
class SweepCurve:
    key: str
    title: str
    renders: str  # what a value re-renders: "local", "reference" or "both"
    values: list
    error: list  # mean over seeds
    lo: list
    hi: list
    seeds: int
    note: str = ""


@dataclass
class Analysis:
    scene: Scene
    plan: Plan
    local: Frame  # the scene's own local configuration
    reference: Frame  # the converged reference (mean of the halves)
    metrics: dict  # name → value, local against reference
    floor: dict  # name → value between the two halves
    chain: list
    steps: list
    best_fit: dict
    factors: list  # (name, text): light fall-off, clamping, point vs area … named
    notes: list
    timings: dict  # stage → seconds
    maps: dict = field(default_factory=dict)  # name → (H, W) per-pixel map, local vs reference
    speed: list = field(default_factory=list)
    speed_summary: str = ""
    speed_load: dict = field(default_factory=dict)  # load average while timing (reports.speed)
    sweeps: list = field(default_factory=list)
    direct_layers: dict = field(default_factory=dict)
    status: str = "ok"  # "ok" | "warn": the reference did not converge (`problems` say how)
    problems: list = field(default_factory=list)  # why the reference is not to be trusted, in words
    warnings: list = field(default_factory=list)  # scenes.lint: input the renderers do not use
    mapping: list = field(default_factory=list)  # scenes.lint.reference_mapping: what the reference ignores
    opengl: Frame | None = None  # the real-OpenGL image of the scene, when GL is available
    opengl_note: str = ""  # why there is none, or what it could not draw
    program: object = None  # reports.program.ProgramResult: a user's GLSL program, graded
    rounds: list = field(default_factory=list)  # the reference budget: one dict per round of samples
    halves: tuple = ()  # the reference's two independent halves (Frames)

    def within_noise(self, name: str) -> bool:
        return M.within_noise(name, self.metrics.get(name), self.floor.get(name))

    @property
    def waterfall(self) -> dict:
        """Bars of the waterfall: start, one signed delta per step, end; and the floor."""
        return {"start": (self.chain[0].label, self.chain[0].error),
                "steps": [(s.cause, s.delta) for s in self.steps],
                "noise": [s.noise for s in self.steps], "resolved": [s.resolved for s in self.steps],
                "end": (self.chain[-1].label, self.chain[-1].error),
                "floor": self.floor.get(ERROR), "metric": M.METRICS[ERROR].label}
