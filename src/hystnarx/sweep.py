"""Monte Carlo robustness sweep of a designed loop (plant variants × noise × references).

:func:`robustness_sweep` draws ``n_variants`` plant variants of a designed loop — for the
circuit every R, L, C within a tolerance, for any plant the parameters the user names with
a distribution — each with its own measurement-noise seed and reference set, runs the
compensated loop (PID → inverse → plant, Fig. 5) and the uncompensated one (PID → plant)
on every reference of the set, and returns one row per variant (:class:`SweepResult`).

Execution and determinism
-------------------------
Every variant is drawn **up front** in the calling process from ``(seed, index)`` only
(:class:`numpy.random.SeedSequence`), so variant ``i`` is the same in a sweep of 10 or of
10 000 variants and on 1 or 64 workers. A task is a pure function of the shared data (the
loop specification with its model, and the reference sets: sent once per worker by
:func:`hystnarx.execution.run_tasks`), the variant's small configuration record, and
nothing else; it returns a small record of numbers. The error measures are summed by a
compiled sequential loop, so they do not depend on the memory alignment of the arrays in
the worker that ran them.

The loop
--------
:class:`LoopSpec` is the typed description of a designed loop a sweep needs: the plant (a
name of :func:`hystnarx.plants.make_plant` with constructor arguments), the NARX model of
the inverse compensator, the PID gains of the compensated and of the uncompensated loop,
the actuator limits, the sample rate and the loop structure. A result of the design API
maps onto it field by field (see :class:`LoopSpec`).

Measures (per loop and variant)
-------------------------------
* ``rmse``: tracking RMSE of ``y`` against ``r`` over every reference of the set, pooled,
  after the first ``skip_s`` seconds of each (output units);
* steps are the samples where a reference changes and then holds for at least
  ``min_hold_s``; per step of size ``Δ``: ``overshoot_pct`` = largest excursion beyond the
  new level in the direction of the step, ``sse_pct`` = distance of the mean output over
  the last 10 % of the hold from the level, ``ripple_pct`` = peak-to-peak output over the
  last 25 % of the hold, all in % of ``|Δ|``; the row holds the worst over the steps;
* ``diverged``: the simulation diverged (:class:`~hystnarx.errors.DivergenceError`);
  ``stable``: not diverged and the ripple at every step below ``ripple_limit_pct`` (no
  limit cycle).
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import math
import os
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numba import njit

from ._fileio import atomic_write_text, check_output_path
from ._validation import as_signal, check_choice, check_scalar
from .closedloop import CORRECTIONS, STRUCTURES, LoopResult, closed_loop
from .control.pid import PID, PIDGains
from .design.result import LoopDesign
from .design.simulate import prefiltered
from .errors import DivergenceError, InputError
from .execution import run_tasks, start_fork_server
from .inverse import InverseCompensator
from .narx.model import PolynomialNARX
from .plants import CircuitParameters, HystereticCircuit, available_plants, make_plant

__all__ = [
    "CIRCUIT_COMPONENTS",
    "LoopSpec",
    "SweepResult",
    "default_references",
    "draw_variants",
    "robustness_sweep",
]

#: The circuit's components a tolerance applies to (resistors, inductors, capacitors).
CIRCUIT_COMPONENTS = ("R1", "R2", "R3", "R4", "R5", "R6", "R7", "R8", "L1", "L2", "C1", "C2")
DISTRIBUTIONS = ("uniform", "normal")
#: Quantiles of :meth:`SweepResult.summary` (fractions).
QUANTILES = (0.05, 0.5, 0.95)
MEASURES = ("rmse", "sse_pct", "overshoot_pct", "ripple_pct")
LOOPS = ("comp", "uncomp")


# ============================================================================ the loop


@dataclass(frozen=True)
class LoopSpec:
    """A designed loop, as far as a robustness sweep needs it.

    Parameters
    ----------
    plant : str
        A plant name of :func:`hystnarx.plants.make_plant` (``"circuit:paper-dynamics"``,
        ``"backlash"``, …).
    model : PolynomialNARX or None
        The model the inverse compensator is derived from (eq. 16); ``None``: no
        compensated loop.
    gains : PIDGains
        PID of the compensated loop (``time_unit`` ``"samples"`` or ``"s"``).
    baseline_gains : PIDGains or None
        PID of the uncompensated loop; ``None`` uses ``gains`` (the paper's Table 2 compares
        the same heuristic PID with and without the inverse).
    u_min, u_max : float
        Actuator limits (input units).
    fs : float or None
        Sample rate in Hz (default: the plant's).
    plant_params : mapping
        Constructor arguments of the nominal plant (for the circuit, fields of
        :class:`~hystnarx.plants.CircuitParameters` are accepted too).
    structure : {"series", "feedforward"}
        Loop structure: ``"series"`` is Fig. 5 (PID → inverse → plant); ``"feedforward"``
        is ``u = inverse(r) + PID(r − y)`` (:func:`~hystnarx.closedloop.closed_loop`).
    sign_mode : {"consistent", "previous"}
        Sign resolution of the inverse (``docs/inverse.md``).
    dead_band : float or "auto"
        The inverse's direction memory (:class:`~hystnarx.inverse.InverseCompensator`;
        ``design_loop`` uses ``"auto"``); 0: off.
    noise_rms : float
        RMS of the measurement noise (output units); each variant has its own seed.
    compensated_limits : (float, float) or None
        Limits of the compensated PID's output (a wanted output, output units); ``None``:
        ``(u_min, u_max)``, as ``hystnarx reproduce`` does.
    compare_uncompensated : bool
        Also run the uncompensated loop.
    reference_rate, baseline_reference_rate : float
        Largest change per sample of the reference the compensated (uncompensated) loop's
        controller sees: a causal rate-limiting prefilter (``design_loop``'s
        ``tuning.reference_rate``); ``inf``: none. Measures are taken against the given
        reference.
    reference_accel, baseline_reference_accel : float
        The prefilter's acceleration limits (``tuning.reference_accel``, output units per
        sample², :func:`~hystnarx.design.simulate.rate_limited`); ``inf``: none.
    u_rest : float or None
        The plant input that holds its initial state; ``None``: 0 if ``u_min ≤ 0 ≤ u_max``,
        else ``u_min`` (as ``design_loop``).
    correction : {"input", "reference"}
        Feed-forward structure: where the PID's correction enters
        (:func:`~hystnarx.closedloop.closed_loop`; :meth:`from_design` takes the design's).

    Notes
    -----
    A result of the design API maps onto this class: :meth:`from_design`.
    """

    plant: str
    model: PolynomialNARX | None
    gains: PIDGains
    baseline_gains: PIDGains | None = None
    u_min: float = -10.0
    u_max: float = 10.0
    fs: float | None = None
    plant_params: Mapping[str, Any] = field(default_factory=dict)
    structure: str = "series"
    sign_mode: str = "consistent"
    dead_band: float | str = 0.0
    noise_rms: float = 0.0
    compensated_limits: tuple[float, float] | None = None
    compare_uncompensated: bool = True
    reference_rate: float = math.inf
    baseline_reference_rate: float = math.inf
    u_rest: float | None = None
    correction: str = "input"
    reference_accel: float = math.inf
    baseline_reference_accel: float = math.inf

    def __post_init__(self) -> None:
        if not isinstance(self.plant, str) or self.plant not in available_plants():
            raise InputError("plant", f"must be one of {', '.join(available_plants())}; "
                                      f"got {self.plant!r}")
        if self.model is not None and not isinstance(self.model, PolynomialNARX):
            raise InputError("model", f"must be a PolynomialNARX or None, got "
                                      f"{type(self.model).__name__}")
        for name in ("gains", "baseline_gains"):
            g = getattr(self, name)
            if not (isinstance(g, PIDGains) or (g is None and name == "baseline_gains")):
                raise InputError(name, f"must be PIDGains, got {type(g).__name__}")
        u_min = check_scalar(self.u_min, "u_min")
        u_max = check_scalar(self.u_max, "u_max")
        if not u_min < u_max:
            raise InputError("u_max", f"must exceed u_min ({u_min:g}), got {u_max:g}")
        object.__setattr__(self, "u_min", u_min)
        object.__setattr__(self, "u_max", u_max)
        if self.fs is not None:
            object.__setattr__(self, "fs", check_scalar(self.fs, "fs", positive=True))
        if not isinstance(self.plant_params, Mapping):
            raise InputError("plant_params", "must be a mapping of constructor arguments")
        object.__setattr__(self, "plant_params", dict(self.plant_params))
        check_choice(self.structure, "structure", STRUCTURES)
        check_choice(self.correction, "correction", CORRECTIONS)
        check_choice(self.sign_mode, "sign_mode", ("consistent", "previous"))
        if self.dead_band != "auto":
            object.__setattr__(self, "dead_band",
                               check_scalar(self.dead_band, "dead_band", nonnegative=True))
        object.__setattr__(self, "noise_rms",
                           check_scalar(self.noise_rms, "noise_rms", nonnegative=True))
        if self.compensated_limits is not None:
            lo, hi = (check_scalar(v, "compensated_limits") for v in self.compensated_limits)
            if not lo < hi:
                raise InputError("compensated_limits", "must be increasing")
            object.__setattr__(self, "compensated_limits", (lo, hi))
        if self.model is None and not self.compare_uncompensated:
            raise InputError("model", "is needed unless compare_uncompensated is True")
        for name in ("reference_rate", "baseline_reference_rate", "reference_accel",
                     "baseline_reference_accel"):
            object.__setattr__(self, name, _check_rate(getattr(self, name), name))
        rest = self.u_rest
        if rest is None:
            rest = 0.0 if u_min <= 0.0 <= u_max else u_min
        object.__setattr__(self, "u_rest", check_scalar(rest, "u_rest"))

    @classmethod
    def from_design(
        cls,
        design: LoopDesign,
        *,
        plant_name: str | None = None,
        params: Mapping[str, Any] | None = None,
        noise_rms: float = 0.0,
        compare_uncompensated: bool = True,
    ) -> LoopSpec:
        """The loop of a :func:`~hystnarx.design.design_loop` result, for a sweep.

        Parameters
        ----------
        design : LoopDesign
            Either structure (series or feed-forward), with or without the inverse.
        plant_name : str, optional
            The plant's name for :func:`~hystnarx.plants.make_plant` (default: the one the
            design records, ``design.plant_name``).
        params : mapping, optional
            Its constructor arguments (default ``design.plant_params``): the nominal plant
            the variants vary around. The design's sample rate is added.
        noise_rms : float
            Measurement noise of the sweep (output units).
        compare_uncompensated : bool
            Also run the loop without the inverse, with the gains of ``design.baseline``
            (the design's own gains when it has no baseline).

        Returns
        -------
        LoopSpec
            The model, gains, actuator range, PID limits (:attr:`LoopDesign.pid_limits`),
            reference prefilter, structure and sample rate of the design: the sweep's
            nominal variant runs exactly the design's verification loop (same numbers).
        """
        if not isinstance(design, LoopDesign):
            raise InputError("design", f"must be a LoopDesign (hystnarx.design_loop), got "
                                       f"{type(design).__name__}")
        name = plant_name if plant_name is not None else design.plant_name
        if name is None:
            raise InputError("plant_name", "the design does not record its plant: give the "
                                           "name of hystnarx.plants.make_plant it was built "
                                           "with (and params=its constructor arguments)")
        kwargs = dict(design.plant_params if params is None else params)
        base = design.baseline
        lo, hi = design.input_range
        comp = design.compensated and design.model is not None
        return cls(
            plant=name,
            model=design.model if comp else None,
            gains=design.gains,
            baseline_gains=(base.gains if base is not None else None) if comp else None,
            u_min=lo,
            u_max=hi,
            fs=design.fs,
            plant_params=kwargs,
            structure=design.structure,
            correction=design.correction,
            sign_mode=design.sign_mode,
            dead_band=design.dead_band,
            noise_rms=noise_rms,
            compensated_limits=design.pid_limits if comp else None,
            compare_uncompensated=bool(compare_uncompensated) or not comp,
            reference_rate=design.tuning.reference_rate if comp else math.inf,
            baseline_reference_rate=(base.tuning.reference_rate if base is not None and comp
                                     else design.tuning.reference_rate),
            reference_accel=design.tuning.reference_accel if comp else math.inf,
            baseline_reference_accel=(base.tuning.reference_accel if base is not None and comp
                                      else design.tuning.reference_accel),
        )

    def nominal_plant(self) -> Any:
        """The plant with its nominal parameters."""
        return _build_plant(self, {})

    def simulate(
        self,
        reference: Any,
        *,
        compensated: bool = True,
        values: Mapping[str, Any] | None = None,
        noise_seed: int | None = None,
        compensator: InverseCompensator | None = None,
        on_divergence: str = "raise",
    ) -> LoopResult:
        """One run of the compensated (or uncompensated) loop on a plant variant.

        Parameters
        ----------
        reference : array_like
            The reference (output units).
        compensated : bool
            The loop with the inverse (needs ``model``) or without it.
        values : mapping, optional
            Parameter values replacing nominal ones (a variant); default the nominal plant.
        noise_seed : int, optional
            Seed of the measurement noise (``noise_rms``).
        compensator : InverseCompensator, optional
            A compensator of ``model`` to reuse (it is reset); default a new one.
        on_divergence : {"raise", "result"}
            As :func:`~hystnarx.closedloop.closed_loop`.

        Returns
        -------
        LoopResult
            Its ``reference`` is the given one (before the prefilter).
        """
        r = as_signal(reference, "reference", min_length=2)
        check_choice(on_divergence, "on_divergence", ("raise", "result"))
        if compensated and self.model is None:
            raise InputError("compensated", "needs a model (the spec has none)")
        if compensated and compensator is None:
            compensator = self.compensator()
        return _simulate(self, _build_plant(self, values or {}), r,
                         compensator=compensator if compensated else None,
                         noise_seed=noise_seed, on_divergence=on_divergence)

    def compensator(self) -> InverseCompensator:
        """A new inverse compensator of ``model`` for this loop (eq. 16)."""
        if self.model is None:
            raise InputError("model", "the spec has no model to derive an inverse from")
        return InverseCompensator(self.model, sign_mode=self.sign_mode, u_min=self.u_min,
                                  u_max=self.u_max, dead_band=self.dead_band)


def _check_rate(value: Any, name: str) -> float:
    """A rate limit: a number > 0, ``inf`` allowed (no limit)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not value > 0:
        raise InputError(name, f"must be a number > 0 (inf: no prefilter), got {value!r}")
    return float(value)


def _simulate(spec: LoopSpec, plant: Any, r: np.ndarray, *, compensator: Any,
              noise_seed: int | None, on_divergence: str = "raise") -> LoopResult:
    """The loop of ``spec`` on ``plant``: with ``compensator``, or the uncompensated one."""
    if compensator is not None:
        gains, rate, accel = spec.gains, spec.reference_rate, spec.reference_accel
        limits = spec.compensated_limits or (spec.u_min, spec.u_max)
    else:
        gains = spec.baseline_gains or spec.gains
        rate, accel = spec.baseline_reference_rate, spec.baseline_reference_accel
        limits = (spec.u_min, spec.u_max)
    res = closed_loop(plant, prefiltered(plant, r, rate, accel), pid=_pid(gains, plant.fs, limits),
                      compensator=compensator, noise_rms=spec.noise_rms, seed=noise_seed,
                      u_min=spec.u_min, u_max=spec.u_max, u_rest=spec.u_rest,
                      structure=spec.structure, correction=spec.correction,
                      on_divergence=on_divergence)
    res.reference = r[:res.reference.shape[0]]
    return res


def _is_circuit(spec: LoopSpec) -> bool:
    return spec.plant.startswith("circuit:")


_CIRCUIT_FIELDS = frozenset(f.name for f in fields(CircuitParameters))


def _build_plant(spec: LoopSpec, drawn: Mapping[str, Any]) -> Any:
    """The plant of ``spec`` with the values ``drawn`` replacing nominal ones."""
    kwargs = {**spec.plant_params, **drawn}
    if spec.fs is not None:
        kwargs["fs"] = spec.fs
    if not _is_circuit(spec):
        return make_plant(spec.plant, **kwargs)
    comp = {k: kwargs.pop(k) for k in list(kwargs) if k in _CIRCUIT_FIELDS}
    preset = spec.plant.split(":", 1)[1]
    params = kwargs.pop("params", None) or CircuitParameters.preset(preset)
    if comp:
        params = params.replace(**comp)
    return HystereticCircuit(params, **kwargs)


def _nominal_values(spec: LoopSpec, names: Sequence[str]) -> dict[str, float]:
    """Nominal values of the circuit components ``names``."""
    preset = spec.plant.split(":", 1)[1]
    params = spec.plant_params.get("params") or CircuitParameters.preset(preset)
    return {n: float(spec.plant_params.get(n, getattr(params, n))) for n in names}


def _pid(gains: PIDGains, fs: float, limits: tuple[float, float]) -> PID:
    dt = 1.0 if gains.time_unit == "samples" else 1.0 / fs
    tf = gains.tf
    if gains.kd != 0 and tf <= 0:  # a pure derivative: filter it at a tenth of kd/kp
        tf = abs(gains.kd) / max(abs(gains.kp), 1e-12) / 10.0
    return PID(gains.kp, gains.ki, gains.kd, dt=dt, tf=tf if tf > 0 else None,
               u_min=limits[0], u_max=limits[1])


# ============================================================================ variants


def _check_distribution(name: str, spec: Any) -> tuple[str, float, float]:
    where = f"parameters[{name!r}]"
    if not (isinstance(spec, (tuple, list)) and len(spec) == 3):
        raise InputError(where, f"must be (kind, a, b) with kind 'uniform' (a = low, b = high)"
                                f" or 'normal' (a = mean, b = std); got {spec!r}")
    kind = check_choice(spec[0], where, DISTRIBUTIONS)
    a = check_scalar(spec[1], where)
    b = check_scalar(spec[2], where)
    if kind == "uniform" and not a <= b:
        raise InputError(where, f"uniform needs low ≤ high, got ({a:g}, {b:g})")
    if kind == "normal" and b < 0:
        raise InputError(where, f"normal needs std ≥ 0, got {b:g}")
    return kind, a, b


def _draw(rng: np.random.Generator, kind: str, a: float, b: float) -> float:
    return float(rng.uniform(a, b) if kind == "uniform" else rng.normal(a, b))


def draw_variants(
    spec: LoopSpec,
    n_variants: int,
    *,
    tolerance: float | None = None,
    distribution: str = "uniform",
    parameters: Mapping[str, tuple[str, float, float]] | None = None,
    n_reference_sets: int = 1,
    noise_seeds: Sequence[int] | None = None,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Draw every variant of a sweep up front (see :func:`robustness_sweep`).

    Variant ``i`` is drawn from its own generator, seeded by ``(seed, i)`` only: it does not
    depend on ``n_variants`` nor on where it will run.

    Returns
    -------
    list of dict
        One configuration per variant: ``index``, ``values`` (parameter name → drawn
        value), ``noise_seed``, ``reference_set``.
    """
    n_variants = int(check_scalar(n_variants, "n_variants", integer=True, low=1))
    seed = int(check_scalar(seed, "seed", integer=True, nonnegative=True))
    distribution = check_choice(distribution, "distribution", DISTRIBUTIONS)
    components: tuple[str, ...] = ()
    nominal: dict[str, float] = {}
    if tolerance is not None:
        tolerance = check_scalar(tolerance, "tolerance", nonnegative=True, high=0.999)
        if not _is_circuit(spec):
            raise InputError("tolerance", "applies to the circuit's R, L, C; name the "
                                          "parameters of other plants in 'parameters'")
        components = CIRCUIT_COMPONENTS
        nominal = _nominal_values(spec, components)
    dists = {str(k): _check_distribution(str(k), v) for k, v in (parameters or {}).items()}
    clash = set(dists) & set(components)
    if clash:
        raise InputError("parameters", f"{sorted(clash)} already vary with the tolerance")
    if noise_seeds is not None:
        noise_seeds = [int(check_scalar(s, "noise_seeds", integer=True, nonnegative=True))
                       for s in noise_seeds]
        if not noise_seeds:
            raise InputError("noise_seeds", "must not be empty")
    out = []
    for i in range(n_variants):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        values: dict[str, float] = {}
        for name in components:
            if distribution == "uniform":
                f = rng.uniform(-tolerance, tolerance)
            else:  # ± tolerance is the 3-sigma range
                f = rng.normal(0.0, tolerance / 3.0)
            values[name] = nominal[name] * (1.0 + float(f))
        for name, (kind, a, b) in dists.items():
            values[name] = _draw(rng, kind, a, b)
        noise = int(rng.integers(0, 2**31 - 1))
        if noise_seeds is not None:
            noise = noise_seeds[i % len(noise_seeds)]
        ref_set = int(rng.integers(0, n_reference_sets))
        out.append({"index": i, "values": values, "noise_seed": noise, "reference_set": ref_set})
    return out


# ============================================================================ references


def default_references(spec: LoopSpec, *, levels: Sequence[float] | None = None,
                       hold_s: float = 0.5, sine_s: float = 2.0) -> dict[str, np.ndarray]:
    """A reference set: a staircase of steps and a sine, from the nominal plant's rest.

    Parameters
    ----------
    spec : LoopSpec
    levels : sequence of float, optional
        Step levels (output units). Default: for the circuit the steps of Table 2
        (2, −2, 1, 3, −1, 0.5 V); for a zoo plant 25, 75, 50, 90 and 10 % of its
        ``output_range``.
    hold_s, sine_s : float
        Hold time of each step and length of the sine (s).

    Returns
    -------
    dict
        ``{"steps": …, "sine": …}``: each starts with 0.25 s at the rest output; the sine
        runs at 1 Hz around the middle of the levels with 35 % of their span as amplitude.
    """
    plant = spec.nominal_plant()
    fs = float(plant.fs)
    y0 = float(plant.compiled().y0)
    if levels is None:
        if _is_circuit(spec):
            levels = (2.0, -2.0, 1.0, 3.0, -1.0, 0.5)
        elif hasattr(plant, "output_range"):
            lo, hi = plant.output_range
            levels = tuple(lo + f * (hi - lo) for f in (0.25, 0.75, 0.5, 0.9, 0.1))
        else:
            raise InputError("levels", f"give the step levels for plant {spec.plant!r}")
    levels = [check_scalar(v, "levels") for v in levels]
    if not levels:
        raise InputError("levels", "needs at least one level")
    hold = max(2, round(check_scalar(hold_s, "hold_s", positive=True) * fs))
    pre = np.full(round(0.25 * fs), y0)
    steps = np.concatenate([pre, *[np.full(hold, v) for v in levels]])
    mid, span = 0.5 * (max(levels) + min(levels)), max(levels) - min(levels)
    t = np.arange(max(2, round(check_scalar(sine_s, "sine_s", positive=True) * fs))) / fs
    sine = mid + 0.35 * max(span, 1e-9) * np.sin(2 * np.pi * t)
    return {"steps": steps, "sine": np.concatenate([pre + (mid - y0), sine])}


def _check_reference_sets(references: Any) -> list[dict[str, np.ndarray]]:
    if isinstance(references, Mapping):
        references = [references]
    if isinstance(references, (str, bytes)) or not isinstance(references, Sequence) \
            or not references:
        raise InputError("references", "must be a dict {name: signal} or a non-empty list "
                                       "of such dicts (reference sets)")
    out = []
    for j, refs in enumerate(references):
        if not isinstance(refs, Mapping) or not refs:
            raise InputError(f"references[{j}]", "must be a non-empty dict {name: signal}")
        out.append({str(k): as_signal(v, f"references[{j}][{k!r}]", min_length=2)
                    for k, v in refs.items()})
    return out


# ============================================================================ measures


@njit(cache=True)
def _sum_sq(e, start):  # pragma: no cover - compiled
    s = 0.0
    for k in range(start, e.shape[0]):
        s += e[k] * e[k]
    return s


@njit(cache=True)
def _mean(x, a, b):  # pragma: no cover - compiled
    s = 0.0
    for k in range(a, b):
        s += x[k]
    return s / (b - a)


def _steps_of(r: np.ndarray, min_hold: int) -> list[tuple[int, int, float, float]]:
    """``(start, stop, old level, new level)`` of the reference's holds after a change."""
    change = np.flatnonzero(np.diff(r) != 0.0) + 1
    bounds = [*change.tolist(), r.shape[0]]
    out = []
    for s, e in itertools.pairwise(bounds):
        if e - s >= min_hold:
            out.append((s, e, float(r[s - 1]), float(r[s])))
    return out


def _step_measures(y: np.ndarray, steps) -> tuple[float, float, float]:
    """Worst overshoot, SSE and ripple (% of the step size) over ``steps``."""
    if not steps:
        return math.nan, math.nan, math.nan
    over, sse, ripple = [], [], []
    for s, e, r0, r1 in steps:
        d = r1 - r0
        seg = y[s:e]
        over.append(max(0.0, float(np.max((seg - r1) * math.copysign(1.0, d)))) / abs(d))
        n_end = max(1, (e - s) // 10)
        sse.append(abs(_mean(y, e - n_end, e) - r1) / abs(d))
        tail = y[e - max(2, (e - s) // 4):e]
        ripple.append(float(np.max(tail) - np.min(tail)) / abs(d))
    return 100 * max(over), 100 * max(sse), 100 * max(ripple)


def _run_loop(spec: LoopSpec, plant: Any, refs: Mapping[str, np.ndarray], *,
              compensator, noise_seed: int, skip: int, steps: Sequence[list],
              ripple_limit_pct: float) -> dict[str, Any]:
    """The measures of one loop over a reference set (``steps``: :func:`_steps_of` of each
    reference, in order)."""
    sq, n = 0.0, 0
    over, sse, ripple = [], [], []
    for j, r in enumerate(refs.values()):
        try:
            res = _simulate(spec, plant, r, compensator=compensator, noise_seed=noise_seed + j)
        except DivergenceError:
            return {"rmse": math.nan, "sse_pct": math.nan, "overshoot_pct": math.nan,
                    "ripple_pct": math.nan, "stable": False, "diverged": True}
        e = res.y - r
        start = min(skip, e.shape[0] - 1)
        sq += _sum_sq(e, start)
        n += e.shape[0] - start
        o, s, p = _step_measures(res.y, steps[j])
        over.append(o)
        sse.append(s)
        ripple.append(p)

    def worst(v):
        v = [x for x in v if not math.isnan(x)]
        return max(v) if v else math.nan

    rip = worst(ripple)
    return {"rmse": math.sqrt(sq / n), "sse_pct": worst(sse), "overshoot_pct": worst(over),
            "ripple_pct": rip, "stable": not rip > ripple_limit_pct, "diverged": False}


_WORKER_CACHE: dict[tuple[str, int], Any] = {}


def _compensator(shared: Mapping[str, Any]) -> InverseCompensator | None:
    """The run's compensator, one copy per worker thread (the loop resets its state).

    The caller derives it once (:func:`robustness_sweep`, eq. 16) and ships it with the
    shared data, so a worker neither derives the inverse nor checks its invertibility
    again. One copy per thread: a Dask worker with several threads runs tasks
    concurrently, and a compensator carries state during a run.
    """
    made = shared["compensator"]
    if made is None:
        return None
    key = (shared["token"], threading.get_ident())
    if key not in _WORKER_CACHE:
        for k in [k for k in _WORKER_CACHE if k[0] != key[0]]:  # an earlier sweep's
            _WORKER_CACHE.pop(k, None)
        _WORKER_CACHE[key] = copy.deepcopy(made)
    return _WORKER_CACHE[key]


def _sweep_chunk(shared: Mapping[str, Any], configs: Sequence[Mapping[str, Any]],
                 seed: int) -> list[dict]:
    """A task: consecutive variants, each ``{"value": …}`` or ``{"error", "traceback"}``.

    A variant that raises does not stop the others of its chunk (nor the sweep).
    """
    del seed  # the variants' randomness was drawn up front (their "noise_seed")
    out = []
    for config in configs:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            rec = {"value": _variant(shared, config)}
        except Exception as exc:  # a failing variant is a row, never the end of the run
            rec = {"error": f"{type(exc).__name__}: {exc}",
                   "traceback": traceback.format_exc()}
        rec["time_s"] = time.perf_counter() - t0
        rec["cpu_s"] = time.process_time() - c0
        out.append(rec)
    return out


def _variant(shared: Mapping[str, Any], config: Mapping[str, Any]) -> dict:
    """One variant: build its plant, run the compensated and uncompensated loops."""
    spec: LoopSpec = shared["spec"]
    plant = _build_plant(spec, config["values"])
    refs = shared["references"][config["reference_set"]]
    kw = dict(noise_seed=config["noise_seed"], skip=shared["skip"],
              steps=shared["steps"][config["reference_set"]],
              ripple_limit_pct=shared["ripple_limit_pct"])
    out: dict[str, Any] = {}
    if spec.model is not None:
        out["comp"] = _run_loop(spec, plant, refs, compensator=_compensator(shared), **kw)
    if spec.compare_uncompensated:
        out["uncomp"] = _run_loop(spec, plant, refs, compensator=None, **kw)
    return out


# ============================================================================ result


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


@dataclass
class SweepResult:
    """The table of a robustness sweep: one row per variant, in variant order.

    Attributes
    ----------
    rows : list of dict
        ``index``, ``reference_set``, ``noise_seed``, the drawn parameters, then per loop
        (``comp_`` compensated, ``uncomp_`` uncompensated) ``rmse``, ``sse_pct``,
        ``overshoot_pct``, ``ripple_pct``, ``stable``, ``diverged``, and ``error`` (empty,
        or ``"ExceptionType: message"`` for a variant whose task raised).
    columns : list of str
        Column order of :meth:`to_csv`.
    parameters : list of str
        Names of the drawn parameters.
    failures : list of dict
        ``index``, ``config``, ``error`` and ``traceback`` of each variant whose task raised.
    seed : int
    time_s : float
        Wall time of the sweep (s).
    task_times_s : list of float
        Time spent computing each variant on its worker (s, wall), in variant order.
    task_cpu_s : list of float
        CPU time of the worker process during each variant (s; all its threads, so a
        value above the wall time means threads besides the task's were busy).
    """

    rows: list[dict[str, Any]]
    columns: list[str]
    parameters: list[str]
    failures: list[dict[str, Any]]
    seed: int
    time_s: float = 0.0
    task_times_s: list[float] = field(default_factory=list, repr=False)
    task_cpu_s: list[float] = field(default_factory=list, repr=False)

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> np.ndarray:
        """One column as an array (``nan`` where it is missing)."""
        if name not in self.columns:
            raise InputError("name", f"must be one of {', '.join(self.columns)}; got {name!r}")
        return np.array([r.get(name, math.nan) for r in self.rows], dtype=float)

    def summary(self) -> dict[str, Any]:
        """Quantiles (5, 50, 95 %) of each measure per loop, and the stability fractions.

        Quantiles are over the variants that ran and did not diverge; ``None`` when none.
        """
        out: dict[str, Any] = {"n_variants": len(self.rows), "n_failed": len(self.failures)}
        for loop in LOOPS:
            if f"{loop}_rmse" not in self.columns:
                continue
            ok = [r for r in self.rows if not r["error"]]
            block: dict[str, Any] = {
                "stable_fraction": (float(np.mean([bool(r[f"{loop}_stable"]) for r in ok]))
                                    if ok else None),
                "diverged_fraction": (float(np.mean([bool(r[f"{loop}_diverged"])
                                                     for r in ok])) if ok else None),
            }
            for m in MEASURES:
                v = self.column(f"{loop}_{m}")
                v = v[np.isfinite(v)]
                block[m] = ({f"q{round(100 * q):02d}": float(np.quantile(v, q))
                             for q in QUANTILES} if v.size else None)
            out["compensated" if loop == "comp" else "uncompensated"] = block
        return out

    def to_csv(self, path: str | os.PathLike | None = None) -> str:
        """The table as CSV text; written atomically to ``path`` when given."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([repr(v) if isinstance(v, float) else str(v)
                        for v in (r.get(c, "") for c in self.columns)])
        text = buf.getvalue()
        if path is not None:
            atomic_write_text(check_output_path(path, "path"), text, name="path")
        return text

    def table(self, max_rows: int = 20) -> str:
        """A plain-text view of the first ``max_rows`` rows."""
        cols = [c for c in self.columns if c not in ("noise_seed",)]
        lines = ["  ".join(cols)]
        lines += ["  ".join(_fmt(r.get(c, "")) for c in cols) for r in self.rows[:max_rows]]
        if len(self.rows) > max_rows:
            lines.append(f"… {len(self.rows) - max_rows} more rows")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: summary, failures (without tracebacks) and the rows."""
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v

        return {"seed": self.seed, "time_s": self.time_s, "summary": self.summary(),
                "parameters": self.parameters,
                "failures": [{k: f[k] for k in ("index", "config", "error")}
                             for f in self.failures],
                "rows": [{k: clean(v) for k, v in r.items()} for r in self.rows]}

    def figure(self) -> Any:
        """Histograms of RMSE, overshoot and SSE, compensated vs uncompensated."""
        from .plotting import sweep_histograms

        data = {m: {("compensated" if loop == "comp" else "uncompensated"):
                    self.column(f"{loop}_{m}") for loop in LOOPS
                    if f"{loop}_{m}" in self.columns}
                for m in ("rmse", "overshoot_pct", "sse_pct")}
        return sweep_histograms(data, title=f"{len(self.rows)} variants, seed {self.seed}")


def _rows(configs, outcomes, spec: LoopSpec, names: list[str]):
    loops = [lp for lp, on in (("comp", spec.model is not None),
                               ("uncomp", spec.compare_uncompensated)) if on]
    cols = ["index", "reference_set", "noise_seed", *names]
    cols += [f"{lp}_{m}" for lp in loops for m in (*MEASURES, "stable", "diverged")]
    cols.append("error")
    rows, failures = [], []
    for cfg, res in zip(configs, outcomes):
        row: dict[str, Any] = {"index": cfg["index"], "reference_set": cfg["reference_set"],
                               "noise_seed": cfg["noise_seed"], **cfg["values"]}
        error = res.get("error")
        for lp in loops:
            rec = res["value"][lp] if error is None else {}
            for m in MEASURES:
                row[f"{lp}_{m}"] = float(rec.get(m, math.nan))
            row[f"{lp}_stable"] = bool(rec.get("stable", False))
            row[f"{lp}_diverged"] = bool(rec.get("diverged", False))
        row["error"] = error or ""
        if error is not None:
            failures.append({"index": cfg["index"], "config": cfg, "error": error,
                             "traceback": res.get("traceback")})
        rows.append(row)
    return rows, cols, failures


# ============================================================================ entry point


def robustness_sweep(
    loop: LoopSpec | LoopDesign,
    *,
    n_variants: int,
    tolerance: float | None = None,
    distribution: str = "uniform",
    parameters: Mapping[str, tuple[str, float, float]] | None = None,
    references: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
    noise_seeds: Sequence[int] | None = None,
    skip_s: float = 0.25,
    min_hold_s: float = 0.1,
    ripple_limit_pct: float = 5.0,
    scheduler: Any = None,
    n_workers: int | None = None,
    chunk_size: int | None = None,
    seed: int = 0,
    progress: bool | Callable[[int, int, int], None] = True,
) -> SweepResult:
    """Monte Carlo robustness of a designed loop over plant variants, noise and references.

    Parameters
    ----------
    loop : LoopSpec or LoopDesign
        The designed loop (plant, model of the inverse, PID gains, limits, structure); a
        :func:`~hystnarx.design.design_loop` result that records its plant's name is
        taken as :meth:`LoopSpec.from_design` of it.
    n_variants : int
        Number of plant variants (rows of the table).
    tolerance : float, optional
        Circuit only: every R, L, C (:data:`CIRCUIT_COMPONENTS`) varies within
        ``± tolerance`` of its nominal value (a fraction, e.g. 0.05 for ± 5 %).
    distribution : {"uniform", "normal"}
        Of the tolerance: uniform on ``± tolerance``, or normal with ``± tolerance`` as the
        3σ range.
    parameters : mapping, optional
        Further parameters of any plant (constructor arguments; for the circuit also
        :class:`~hystnarx.plants.CircuitParameters` fields) with their distribution:
        ``("uniform", low, high)`` or ``("normal", mean, std)``, in the parameter's unit.
    references : dict or list of dict, optional
        A reference set ``{name: signal}`` (every variant runs each of its signals), or a
        list of sets (each variant draws one). Default :func:`default_references`.
    noise_seeds : sequence of int, optional
        Measurement-noise seeds, used in turn (variant ``i`` takes ``noise_seeds[i % len]``);
        default: one drawn per variant. The noise level is ``loop.noise_rms``.
    skip_s : float
        Start of the RMSE window in each reference (s): the pre-roll is not scored.
    min_hold_s : float
        Shortest hold (s) of a reference level counted as a step.
    ripple_limit_pct : float
        Ripple after a step (% of the step size) above which a loop counts as not stable.
    scheduler, n_workers, progress
        Where and how the variants run: see :func:`hystnarx.execution.run_tasks` (local
        processes by default, ``"local"`` a Dask ``LocalCluster``, ``"tcp://host:8786"``
        an existing Dask cluster).
    chunk_size : int, optional
        Variants per task (default ``n_variants // 64``, between 1 and 32): a circuit
        variant takes milliseconds, less than a task's round trip, so consecutive variants
        travel together. The table does not depend on it; the progress counter counts tasks.
    seed : int
        Seed of the draws. The table depends on it only (not on the workers).

    Returns
    -------
    SweepResult

    Raises
    ------
    InputError
        A bad argument (named). A variant whose parameters are invalid is not an error of
        the sweep: its row carries the error and its configuration is in ``failures``.

    Examples
    --------
    >>> spec = LoopSpec("backlash", None, PIDGains(0.3, 0.05, time_unit="samples"),
    ...                 u_min=-5, u_max=5)
    >>> res = robustness_sweep(spec, n_variants=3, n_workers=1, progress=False,
    ...                        parameters={"half_width": ("uniform", 0.4, 0.8)})
    >>> len(res), res.failures
    (3, [])
    """
    if isinstance(loop, LoopDesign):
        if loop.plant_name is None:
            raise InputError("loop", "this design does not record its plant's name: sweep "
                                     "LoopSpec.from_design(design, plant_name=..., "
                                     "params=...)")
        loop = LoopSpec.from_design(loop)
    if not isinstance(loop, LoopSpec):
        raise InputError("loop", f"must be a LoopSpec or a LoopDesign, got "
                                 f"{type(loop).__name__}")
    # the local workers' fork server imports while this process prepares the run
    start_fork_server(_sweep_chunk, n_workers=n_workers, scheduler=scheduler)
    ref_sets = _check_reference_sets(default_references(loop) if references is None
                                     else references)
    configs = draw_variants(loop, n_variants, tolerance=tolerance, distribution=distribution,
                            parameters=parameters, n_reference_sets=len(ref_sets),
                            noise_seeds=noise_seeds, seed=seed)
    fs = float(loop.fs if loop.fs is not None else loop.nominal_plant().fs)
    min_hold = max(2, round(check_scalar(min_hold_s, "min_hold_s", positive=True) * fs))
    t0 = time.perf_counter()
    shared = {
        "token": uuid.uuid4().hex,
        "spec": loop,
        "references": ref_sets,
        "skip": round(check_scalar(skip_s, "skip_s", nonnegative=True) * fs),
        "min_hold": min_hold,
        # the steps of every reference, found once (they do not depend on the variant)
        "steps": [[_steps_of(r, min_hold) for r in refs.values()] for refs in ref_sets],
        "ripple_limit_pct": check_scalar(ripple_limit_pct, "ripple_limit_pct", positive=True),
        # derived (and checked for invertibility) once, here, not in every worker
        "compensator": loop.compensator() if loop.model is not None else None,
    }
    if chunk_size is None:
        chunk_size = max(1, min(32, len(configs) // 64))
    chunk_size = int(check_scalar(chunk_size, "chunk_size", integer=True, low=1))
    chunks = [configs[i:i + chunk_size] for i in range(0, len(configs), chunk_size)]
    results = run_tasks(_sweep_chunk, chunks, shared=shared, seed=seed, scheduler=scheduler,
                        n_workers=n_workers, progress=progress)
    outcomes: list[dict] = []
    for chunk, r in zip(chunks, results):
        if r.ok:
            outcomes += r.value
        else:  # the task itself failed (its worker died twice, …): every variant of it
            outcomes += [{"error": r.error, "traceback": r.traceback, "time_s": 0.0,
                          "cpu_s": 0.0}] * len(chunk)
    wall = time.perf_counter() - t0
    names = list(configs[0]["values"]) if configs else []
    rows, cols, failures = _rows(configs, outcomes, loop, names)
    return SweepResult(rows, cols, names, failures, seed, wall,
                       [o["time_s"] for o in outcomes], [o["cpu_s"] for o in outcomes])
