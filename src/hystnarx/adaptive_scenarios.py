"""Adaptive closed loop and drift scenarios: fixed vs adaptive vs freshly identified inverse.

:func:`adaptive_closed_loop` runs the loop of Fig. 5 (as :func:`hystnarx.closedloop.closed_loop`,
same order of operations, same compiled blocks) and also records the parameter vector the
adaptive compensator's law uses and every sample's status flags.

:func:`run_drift_scenario` runs one scenario on a zoo plant whose hysteresis width and lag
gain drift (:class:`~hystnarx.plants.Drift`: a ±20 % ramp over 60 s, then a step), with the
same PID and the same reference for three compensators:

* ``fixed`` — the inverse of the model identified on the plant before the drift;
* ``adaptive`` — :class:`~hystnarx.inverse.adaptive.AdaptiveInverseCompensator` started from
  that model;
* ``fresh`` — the inverse of a model identified afresh (same structure, same excitation) on
  the plant with its final, drifted parameters.

Identification uses the public pipeline: ``hx.identify`` (least squares on the fixed
structure) then ``hx.refine_free_run`` on 60 s of the paper's excitation (6 Hz filtered
noise, :func:`hystnarx.signals.filtered_noise`). The tracking RMSE is scored over the last
``score_s`` seconds, after the drift has ended.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ._validation import as_signal, check_choice, check_scalar, make_rng
from .closedloop import LoopResult
from .control.pid import PID
from .errors import DivergenceError, InputError
from .inverse import InverseCompensator
from .inverse.adaptive import AdaptiveInverseCompensator
from .narx.identification import identify
from .narx.model import PolynomialNARX
from .narx.online import one_step_rms, steady_state_covariance
from .narx.refine import refine_free_run
from .plants import Drift, make_plant
from .plants.base import Plant
from .signals import filtered_noise

__all__ = [
    "IDENTIFICATION_BAND_HZ",
    "SCENARIO_PLANTS",
    "AdaptiveLoopResult",
    "DriftScenarioResult",
    "adaptive_closed_loop",
    "adaptive_settings",
    "default_drift",
    "drift_reference",
    "identification_data",
    "identify_plant_model",
    "loop_pid",
    "run_drift_scenario",
]

# ----------------------------------------------------------------------- the loop

_KERNELS: dict[tuple[Any, Any, Any], Any] = {}


def _kernel_for(plant_step: Any, pid_step: Any, inv_step: Any) -> Any:
    """Loop kernel with the three steps bound at compile time (one compile per triple)."""
    key = (plant_step, pid_step, inv_step)
    if key in _KERNELS:
        return _KERNELS[key]

    @njit
    def kernel(pp, ps, y0, cp, cs, ip, ist, reference, ahead, noise, u_min, u_max, limit,
               flag_index, c0, c1, every, y, ym, u, v, flags, theta):  # pragma: no cover
        n = reference.shape[0]
        y[0] = y0
        for k in range(n):
            ym[k] = y[k] + noise[k]
            v[k] = pid_step(cp, cs, reference[k], ym[k]) + (ahead[k] - reference[k])
            uk = inv_step(ip, ist, v[k], ym[k])
            if uk > u_max:
                uk = u_max
            elif uk < u_min:
                uk = u_min
            u[k] = uk
            if flag_index >= 0:
                flags[k] = int(ist[flag_index])
            if k % every == 0:
                row = k // every
                for j in range(c1 - c0):
                    theta[row, j] = ist[c0 + j]
            yn = plant_step(pp, ps, uk)
            if k + 1 < n:
                y[k + 1] = yn
                if not (abs(yn) <= limit):
                    return k + 1
        return -1

    _KERNELS[key] = kernel
    return kernel


@dataclass
class AdaptiveLoopResult(LoopResult):
    """A :class:`~hystnarx.closedloop.LoopResult` with the compensator's parameters and flags.

    Attributes
    ----------
    flags : ndarray of uint8
        Status bits of every sample (:class:`~hystnarx.inverse.adaptive.AdaptiveFlag`; the
        low three bits are the law's :class:`~hystnarx.inverse.InverseFlag`).
    t_parameters : ndarray
        Times (s) at which ``parameters`` were recorded.
    parameters : ndarray, shape (len(t_parameters), n_terms)
        θ the law used at those samples (constant rows for a fixed compensator).
    terms : list of str
        The model's terms, one per column of ``parameters``.
    """

    flags: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.uint8))
    t_parameters: np.ndarray = field(default_factory=lambda: np.zeros(0))
    parameters: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    terms: list[str] = field(default_factory=list)


def adaptive_closed_loop(
    plant: Plant,
    reference: ArrayLike,
    *,
    pid: PID,
    compensator: AdaptiveInverseCompensator | InverseCompensator,
    noise_rms: float = 0.0,
    seed: int | None = None,
    u_min: float = -math.inf,
    u_max: float = math.inf,
    limit: float = 1e9,
    u_rest: float = 0.0,
    record_every: int = 1,
    lookahead: int = 0,
) -> AdaptiveLoopResult:
    """The loop of :func:`~hystnarx.closedloop.closed_loop`, recording θ and the flags.

    Parameters are those of :func:`~hystnarx.closedloop.closed_loop` (the compensator is
    required here), plus:

    record_every : int
        θ is recorded every that many samples.
    lookahead : int
        0 (default): the loop of ``closed_loop``, whose signals it equals bit for bit with
        the same arguments (tested). ``L > 0``: the reference is known ``L`` samples ahead
        (the paper's anticipatory scheme) and the compensator's reference is the PID's
        output plus the look-ahead increment, ``v_k = PID(r_k, y_k) + r_{k+L} − r_k``: the
        PID acts on the tracking error at the same sample, the compensator aims at
        ``r_{k+L}``. Use the compensator's ``lead`` for ``L``.

    Raises
    ------
    InputError
        As ``closed_loop``; ``record_every`` not a positive integer; a compensator of
        another type.
    DivergenceError
        The output left ``|y| ≤ limit``.
    """
    if not isinstance(compensator, (AdaptiveInverseCompensator, InverseCompensator)):
        raise InputError("compensator", f"must be an AdaptiveInverseCompensator or an "
                                        f"InverseCompensator, got {type(compensator).__name__}")
    r = as_signal(reference, "reference", min_length=2)
    noise_rms = check_scalar(noise_rms, "noise_rms", nonnegative=True)
    every = int(check_scalar(record_every, "record_every", integer=True, low=1))
    lookahead = int(check_scalar(lookahead, "lookahead", integer=True, nonnegative=True))
    u_lo = check_scalar(u_min, "u_min") if math.isfinite(u_min) else float(u_min)
    u_hi = check_scalar(u_max, "u_max") if math.isfinite(u_max) else float(u_max)
    if not u_lo < u_hi:
        raise InputError("u_min", f"must be below u_max ({u_lo} ≥ {u_hi})")
    limit = check_scalar(limit, "limit", positive=True) if math.isfinite(limit) else limit
    rng = make_rng(seed)
    n = r.shape[0]
    noise = rng.standard_normal(n) * noise_rms if noise_rms > 0 else np.zeros(n)
    cp = plant.compiled()
    y0 = float(cp.y0)
    pid.reset(y0, r0=float(r[0]), y0=y0 + float(noise[0]))
    cpid = pid.compiled()
    compensator.reset(y0, u0=check_scalar(u_rest, "u_rest"))
    ci = compensator.compiled()
    if isinstance(compensator, AdaptiveInverseCompensator):
        sl = compensator.coefficient_slice
        c0, c1 = sl.start, sl.stop
        terms = [str(t) for t in compensator.model0.terms]
        theta0 = None
    else:
        c0 = c1 = 0
        terms = [str(t) for t in compensator.model.terms]
        theta0 = compensator.model.coefficients
    ahead = np.concatenate([r[lookahead:], np.full(min(lookahead, n), r[-1])])[:n]
    n_rec = (n + every - 1) // every
    y, ym, u, v = (np.empty(n) for _ in range(4))
    flags = np.zeros(n, dtype=np.uint8)
    theta = np.zeros((n_rec, c1 - c0))
    kernel = _kernel_for(cp.step, cpid.step, ci.step)
    bad = kernel(cp.params, cp.state, y0, cpid.params, cpid.state, ci.params, ci.state, r, ahead,
                 noise, float(u_lo), float(u_hi), float(limit), int(ci.flag_index), c0, c1, every,
                 y, ym, u, v, flags, theta)
    if bad >= 0:
        raise DivergenceError(f"closed loop diverged at sample {bad}", sample=int(bad))
    if theta0 is not None:
        theta = np.tile(theta0, (n_rec, 1))
    t = np.arange(n) / plant.fs
    return AdaptiveLoopResult(t, r, y, ym, u, v, True, flags=flags,
                              t_parameters=t[::every].copy(), parameters=theta, terms=terms)


# ----------------------------------------------------------------------- scenarios

@dataclass(frozen=True)
class _PlantSpec:
    fs: float
    terms: tuple[str, ...]
    why: str


#: Plants with a drift scenario: loop rate (Hz), NARX structure and why that structure.
#: The structures come from the plants' physics, not from the test references: a play
#: (backlash) or a sum of plays behaves, after a reversal has crossed its gap, as
#: ``x − b·sign(dx)``, the sign(Δx) regressor of the paper; the lag contributes the output
#: lags. The rate puts the lag's time constant at a few samples (eq. 16 is a one-step-ahead
#: inverse: at 800 Hz a 50 ms lag would make it a deadbeat controller).
SCENARIO_PLANTS: dict[str, _PlantSpec] = {
    "backlash": _PlantSpec(
        100.0, ("y[k-1]", "x1[k-1]", "sign(dx1[k-1])"),
        "first-order ZOH lag driven by the play output z ≈ x − b·sign(dx)"),
    "prandtl-ishlinskii": _PlantSpec(
        100.0, ("y[k-1]", "y[k-2]", "x1[k-2]", "sign(dx1[k-2])"),
        "second-order lag driven by Σ plays ≈ W x − C·sign(dx); the input is lumped at lag 2 "
        "because the ZOH of a relative-degree-2 lag has a sampling zero near −1 (an "
        "x1[k-1], x1[k-2] pair identifies with its zero near or outside the unit circle, "
        "whose inverse is unstable)"),
}


def default_drift() -> Drift:
    """The issue's drift: width +20 % and lag gain −20 % over 60 s from 10 s, then a step
    (width ×1.1, gain ×0.9) at 80 s."""
    return Drift(ramp_start_s=10.0, ramp_duration_s=60.0, width_scale_end=1.2,
                 gain_scale_end=0.8, step_time_s=80.0, step_width_scale=1.1,
                 step_gain_scale=0.9)


def drift_reference(plant: Plant, *, duration: float, frequency: float = 0.5,
                    move_s: float = 4.0, hold_s: float = 2.0, amplitude: float = 0.6
                    ) -> np.ndarray:
    """A reference that moves and holds: ``c + A sin θ(t)``, θ advancing ``move_s`` seconds
    at ``frequency`` Hz, then held ``hold_s`` seconds at a crest (constant reference, no
    excitation), repeatedly.

    ``c`` and ``A = amplitude × half range`` come from the plant's ``output_range``.
    """
    fs = plant.fs
    duration = check_scalar(duration, "duration", positive=True)
    lo, hi = plant.output_range
    c, a = 0.5 * (hi + lo), check_scalar(amplitude, "amplitude", positive=True) * 0.5 * (hi - lo)
    t = np.arange(round(duration * fs)) / fs
    period = move_s + hold_s
    block = np.floor(t / period)
    moved = block * move_s + np.minimum(np.mod(t, period), move_s)
    theta = 0.5 * np.pi + 2.0 * np.pi * frequency * moved
    return c + a * np.sin(theta)


#: Band (Hz) of the identification excitation (:func:`identification_data`).
IDENTIFICATION_BAND_HZ = 6.0


def identification_data(plant: Plant, *, seed: int = 1, duration: float = 60.0,
                        rms_fraction: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """6 Hz filtered noise of RMS ``rms_fraction`` × half the input range (centred, clipped
    to ``[u_min, u_max]``) and the plant's response: ``(u, y)``."""
    lo, hi = plant.u_min, plant.u_max
    u = filtered_noise(fs=plant.fs, duration=duration, rms=rms_fraction * 0.5 * (hi - lo),
                       mean=0.5 * (hi + lo), seed=seed, cutoff=IDENTIFICATION_BAND_HZ)
    u = np.clip(u, lo, hi)
    return u, plant.simulate(u)


def identify_plant_model(plant: Plant, terms: tuple[str, ...] | list[str], *, seed: int = 1,
                         duration: float = 60.0, rms_fraction: float = 0.4) -> PolynomialNARX:
    """Least squares then free-run refinement of ``terms`` on :func:`identification_data`."""
    u, y = identification_data(plant, seed=seed, duration=duration, rms_fraction=rms_fraction)
    model = identify(u, y, terms=list(terms), selection="none")
    refined, _ = refine_free_run(model, u, y, max_nfev=100)
    return refined


def adaptive_settings(model: PolynomialNARX, u: ArrayLike, y: ArrayLike, *, fs: float,
                      memory_s: float = 1.0, band_hz: float = IDENTIFICATION_BAND_HZ
                      ) -> dict[str, Any]:
    """Settings of :class:`AdaptiveInverseCompensator` derived from the identification
    record ``(u, y)`` of ``model`` (none from the plant or the test references).

    * ``forgetting = 1 − 1/(memory_s · fs)``; ``adapt="input"``;
    * covariance bound ``trace_max = trace((1 − λ) R⁻¹)``
      (:func:`~hystnarx.narx.online.steady_state_covariance`), ``p0 = trace_max / n``;
    * robust adaptation (docs/adaptive.md): the data filter at the band the model was
      identified in (``prefilter = band_hz / fs``; the excitation of
      :func:`identification_data` is noise low-passed at 6 Hz), and the excitation test at
      the model's one-step residual RMS on the record
      (:func:`~hystnarx.narx.online.one_step_rms`).
    """
    fs = check_scalar(fs, "fs", positive=True)
    memory_s = check_scalar(memory_s, "memory_s", positive=True)
    band_hz = check_scalar(band_hz, "band_hz", positive=True)
    lam = 1.0 - 1.0 / (memory_s * fs)
    p_ss = steady_state_covariance(model, u, y, forgetting=lam, adapt="input")
    bound = float(np.trace(p_ss))
    return {"forgetting": lam, "adapt": "input", "trace_max": bound,
            "p0": bound / p_ss.shape[0], "excitation": one_step_rms(model, u, y),
            "prefilter": band_hz / fs}


def loop_pid(fs: float, *, kp: float = 0.3, ki_per_sample: float = 0.1) -> PID:
    """PI for the compensated system ≈ z^{-L}: ``v = r + kp (r − y) + ki ∫(r − y)``.

    The setpoint weight ``b = (1 + kp)/kp`` feeds the reference through (the inverse does the
    tracking, the PI corrects what the model misses). For ``y_{k+L} = v_k`` the loop's
    poles have modulus ≤ 0.93 for L = 1, 2 with the defaults.
    """
    return PID(kp, ki_per_sample * fs, dt=1.0 / fs, b=(1.0 + kp) / kp)


def _drifted_plant_kwargs(name: str, width: float, gain: float, nominal: Plant) -> dict:
    if name == "backlash":
        return {"half_width": nominal.half_width * width, "gain": nominal.gain * gain}
    return {"thresholds": nominal.thresholds * width, "weights": nominal.weights,
            "gain": nominal.gain * gain}


@dataclass
class DriftScenarioResult:
    """One drift scenario: the three loops on the same reference.

    Attributes
    ----------
    plant : str
        Zoo plant name.
    t : ndarray
        Time (s).
    reference : ndarray
        ``r_k``, what is scored (the loops get it ``L`` samples ahead).
    width_scale, gain_scale : ndarray
        The drift factors applied at every sample.
    loops : dict of str to AdaptiveLoopResult
        ``"fixed"``, ``"adaptive"``, ``"fresh"``.
    tracking_error : dict of str to ndarray
        ``y_k − r_k`` of each loop (over time).
    rmse_last : dict of str to float
        Tracking RMSE over the last ``score_s`` seconds.
    models : dict of str to PolynomialNARX
        ``"initial"`` (before drift), ``"fresh"`` (drifted plant), ``"adaptive_final"``.
    score_s : float
        Length of the scored window (s).
    """

    plant: str
    t: np.ndarray
    reference: np.ndarray
    width_scale: np.ndarray
    gain_scale: np.ndarray
    loops: dict[str, AdaptiveLoopResult]
    tracking_error: dict[str, np.ndarray]
    rmse_last: dict[str, float]
    models: dict[str, PolynomialNARX]
    score_s: float

    @property
    def ratio_vs_fixed(self) -> float:
        """Fixed RMSE / adaptive RMSE (≥ 2 wanted)."""
        return self.rmse_last["fixed"] / self.rmse_last["adaptive"]

    @property
    def ratio_vs_fresh(self) -> float:
        """Adaptive RMSE / fresh-identified RMSE (≤ 1.3 wanted)."""
        return self.rmse_last["adaptive"] / self.rmse_last["fresh"]

    @property
    def parameters(self) -> np.ndarray:
        """θ of the adaptive law over time (rows at ``loops['adaptive'].t_parameters``)."""
        return self.loops["adaptive"].parameters


def run_drift_scenario(
    plant: str = "backlash",
    *,
    drift: Drift | None = None,
    duration: float = 110.0,
    score_s: float = 20.0,
    noise_rms: float = 0.0,
    seed: int = 0,
    memory_s: float = 1.0,
    record_every: int = 10,
    adaptive_options: dict[str, Any] | None = None,
    pid_options: dict[str, float] | None = None,
    reference_options: dict[str, float] | None = None,
) -> DriftScenarioResult:
    """Run the fixed, adaptive and freshly identified compensators on one drifting plant.

    Parameters
    ----------
    plant : str
        A key of :data:`SCENARIO_PLANTS` (``"backlash"``, ``"prandtl-ishlinskii"``).
    drift : Drift, optional
        Default :func:`default_drift`. It must have ended ``score_s`` before the end.
    duration : float
        Length of the run in s.
    score_s : float
        The scored window at the end (s).
    noise_rms : float
        Measurement noise RMS (output units) in the loops (seeded by ``seed``); the
        identification data are noise free.
    seed : int
        Seed of the loops' measurement noise (the identification excitations use seeds
        1 and 2).
    memory_s : float
        RLS memory in seconds: ``forgetting = 1 − 1/(memory_s · fs)``. The other settings
        come from the identification record (:func:`adaptive_settings`): covariance bound,
        ``p0``, data filter and excitation test.
    record_every : int
        θ is recorded every that many samples.
    adaptive_options : dict, optional
        Further keyword arguments of :class:`AdaptiveInverseCompensator` (defaults here:
        the forgetting of ``memory_s`` and ``adapt="input"``: the drift moves the gain and
        the hysteresis width, which enter through the input terms; the output dynamics are
        held at the identified ones).
    pid_options : dict, optional
        Keyword arguments of :func:`loop_pid`.
    reference_options : dict, optional
        Keyword arguments of :func:`drift_reference` (``frequency``, ``move_s``, ``hold_s``,
        ``amplitude``).

    Returns
    -------
    DriftScenarioResult
    """
    check_choice(plant, "plant", tuple(SCENARIO_PLANTS))
    spec = SCENARIO_PLANTS[plant]
    drift = default_drift() if drift is None else drift
    if not isinstance(drift, Drift):
        raise InputError("drift", f"must be a Drift, got {type(drift).__name__}")
    duration = check_scalar(duration, "duration", positive=True)
    score_s = check_scalar(score_s, "score_s", positive=True)
    memory_s = check_scalar(memory_s, "memory_s", positive=True)
    end = drift.ramp_start_s + drift.ramp_duration_s
    if not math.isinf(drift.step_time_s):
        end = max(end, drift.step_time_s)
    if end > duration - score_s:
        raise InputError("duration", f"the drift ends at {end:g} s, inside the scored last "
                                     f"{score_s:g} s of {duration:g} s")
    fs = spec.fs
    nominal = make_plant(plant, fs=fs)
    w_end, g_end = (float(v) for v in drift.scales(duration))
    final = make_plant(plant, fs=fs, **_drifted_plant_kwargs(plant, w_end, g_end, nominal))
    m0 = identify_plant_model(nominal, spec.terms, seed=1)
    m_fresh = identify_plant_model(final, spec.terms, seed=2)
    drifting = make_plant(plant, fs=fs, drift=drift)
    r = drift_reference(drifting, duration=duration, **(reference_options or {}))
    limits = {"u_min": drifting.u_min, "u_max": drifting.u_max}
    u_id, y_id = identification_data(nominal, seed=1)
    opts = {**adaptive_settings(m0, u_id, y_id, fs=fs, memory_s=memory_s),
            **(adaptive_options or {})}
    comps = {
        "fixed": InverseCompensator(m0, output_source="reference", **limits),
        "adaptive": AdaptiveInverseCompensator(m0, output_source="reference", **limits,
                                               **opts),
        "fresh": InverseCompensator(m_fresh, output_source="reference", **limits),
    }
    loops, err, rmse = {}, {}, {}
    n = r.size
    scored = np.arange(n) >= n - round(score_s * fs)
    for key, comp in comps.items():
        res = adaptive_closed_loop(drifting, r, pid=loop_pid(fs, **(pid_options or {})),
                                   compensator=comp, noise_rms=noise_rms, seed=seed,
                                   record_every=record_every, lookahead=comp.lead, **limits)
        loops[key] = res
        err[key] = res.y - r
        rmse[key] = float(np.sqrt(np.mean(err[key][scored] ** 2)))
    adaptive = comps["adaptive"]
    final_theta = loops["adaptive"].parameters[-1]
    models = {"initial": m0, "fresh": m_fresh,
              "adaptive_final": PolynomialNARX(adaptive.model0.terms, final_theta)}
    t = np.arange(n) / fs
    w, g = drift.scales(t)
    return DriftScenarioResult(plant, t, r, w, g, loops, err, rmse, models, score_s)
