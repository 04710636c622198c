"""Polynomial NARX models with hysteresis regressors (paper eq. 3–4, 13).

:class:`PolynomialNARX` holds terms and coefficients and simulates them: one-step-ahead
prediction (vectorised), free-run simulation in which every output-derived signal is computed
from the simulated output (compiled), block n-step-ahead prediction, and an online plant view.
Models are saved as versioned, human-readable JSON and validated on load.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import __version__
from .._fileio import atomic_write_text, is_schema_version, read_json
from .._validation import as_inputs, as_signal, check_choice, check_scalar
from ..errors import DivergenceError, InputError, ModelFileError, TermSyntaxError
from ..limits import check_limit
from ..plants.base import CompiledPlant, Plant
from .lowered import (
    LoweredModel,
    TermTable,
    free_run_kernel,
    n_step_kernel,
    narx_step,
    narx_step_operators,
    one_step_noise_kernel,
    pack_model,
    plant_state,
    regressor_matrix,
    signal_matrix,
)
from .terms import Kind, Term, as_terms, max_lag_of

MODEL_FORMAT = "hystnarx.PolynomialNARX"
SCHEMA_VERSION = 1


class PolynomialNARX:
    """A polynomial NARX model ``y_k = Σ_j θ_j ψ_j,k`` (eq. 3–4, 6).

    Parameters
    ----------
    terms : sequence of Term or str
        The regressors ψ_j, e.g. ``["y[k-1]", "x1[k-1]", "sign(dx1[k-1])"]``.
    coefficients : array_like
        The parameters θ_j, one per term.
    n_inputs : int, optional
        Number of inputs; default: the highest input number any term reads (at least 1).
    err : array_like, optional
        Error-reduction ratio of each term, when the model came from FROLS (printout only).
    metadata : dict, optional
        Free-form JSON-serialisable information (data source, sample rate, …).

    Examples
    --------
    The paper's eq. 13 (x2 = sign(Δx1) and x3 = sign(Δy) are written as sign signals):

    >>> m = PolynomialNARX(
    ...     ["y[k-1]", "x1[k-1]", "sign(dx1[k-1])", "sign(dy[k-1])",
    ...      "y[k-1]*sign(dy[k-1])", "y[k-1]*sign(dx1[k-1])*sign(dy[k-1])"],
    ...     [0.3790, 0.2721, 0.2166, 0.4874, -0.0574, -0.2749])
    >>> m.max_lag
    1
    """

    def __init__(
        self,
        terms: Sequence[Term | str],
        coefficients: ArrayLike,
        *,
        n_inputs: int | None = None,
        err: ArrayLike | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        if hasattr(terms, "__len__"):
            check_limit(len(terms), "MAX_TERMS", "terms", "the number of terms")
        self.terms: list[Term] = as_terms(terms)
        if not self.terms:
            raise InputError("terms", "a model needs at least one term")
        coef = np.asarray(coefficients, dtype=np.float64).reshape(-1)
        if coef.shape[0] != len(self.terms):
            raise InputError(
                "coefficients", f"has {coef.shape[0]} values for {len(self.terms)} terms"
            )
        if not np.all(np.isfinite(coef)):
            raise InputError("coefficients", "must all be finite")
        self.coefficients = coef.copy()
        needed = max(t.n_inputs_needed for t in self.terms)
        if n_inputs is None:
            n_inputs = max(needed, 1)
        if isinstance(n_inputs, bool) or not isinstance(n_inputs, (int, np.integer)):
            raise InputError("n_inputs", f"must be an integer, got {n_inputs!r}")
        if n_inputs < needed:
            raise InputError("n_inputs", f"is {n_inputs} but term(s) read input x{needed}")
        check_limit(int(n_inputs), "MAX_INPUTS", "n_inputs", "the number of inputs")
        self.n_inputs = int(n_inputs)
        self.err = None if err is None else np.asarray(err, dtype=np.float64).reshape(-1)
        if self.err is not None and self.err.shape[0] != len(self.terms):
            raise InputError("err", f"has {self.err.shape[0]} values for {len(self.terms)} terms")
        self.metadata: dict[str, Any] = dict(metadata or {})
        self._table = TermTable.from_terms(self.terms, self.n_inputs)

    # ------------------------------------------------------------------ properties
    @property
    def n_terms(self) -> int:
        """Number of terms."""
        return len(self.terms)

    @property
    def max_lag(self) -> int:
        """Largest lag of any term (the number of initial conditions free-run needs)."""
        return max_lag_of(self.terms)

    @property
    def start(self) -> int:
        """First sample a simulation computes (``max(max_lag, 1)``)."""
        return max(self.max_lag, 1)

    @property
    def has_noise_terms(self) -> bool:
        """True when the model has noise (``e``) terms from extended least squares."""
        return any(f.signal.kind == Kind.NOISE for t in self.terms for f in t.factors)

    @property
    def has_operators(self) -> bool:
        """True when the model reads hysteresis-operator signals (``bw(y; g, h)``)."""
        return bool(self._table.operators)

    def lowered(self) -> LoweredModel:
        """The model in the form the compiled kernels read (:mod:`hystnarx.narx.lowered`)."""
        return LoweredModel(self._table, self.coefficients, self.start)

    def coefficient(self, term: Term | str) -> float:
        """Coefficient of ``term`` (0.0 when the model does not have it)."""
        t = term if isinstance(term, Term) else Term.parse(term)
        try:
            return float(self.coefficients[self.terms.index(t)])
        except ValueError:
            return 0.0

    def process_model(self) -> PolynomialNARX:
        """The model without its noise terms (what free-run simulation uses)."""
        keep = [i for i, t in enumerate(self.terms) if not _is_noise(t)]
        return PolynomialNARX(
            [self.terms[i] for i in keep],
            self.coefficients[keep],
            n_inputs=self.n_inputs,
            err=None if self.err is None else self.err[keep],
            metadata=self.metadata,
        )

    # ------------------------------------------------------------------ data helpers
    def _prepare(self, x: ArrayLike, y: ArrayLike | None) -> tuple[np.ndarray, np.ndarray]:
        xa = as_inputs(x, "x")
        if xa.shape[1] != self.n_inputs:
            raise InputError(
                "x", f"has {xa.shape[1]} input column(s); the model has {self.n_inputs}"
            )
        if y is None:
            return xa, np.zeros(xa.shape[0])
        ya = as_signal(y, "y")
        if ya.shape[0] != xa.shape[0]:
            raise InputError("y", f"has {ya.shape[0]} samples but x has {xa.shape[0]}")
        return xa, ya

    def _check_length(self, n: int) -> None:
        if n <= self.start:
            raise InputError(
                "x",
                f"needs more than {self.start} samples for a model with max lag "
                f"{self.max_lag}, got {n}",
            )

    def regressor_matrix(self, x: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Regressor matrix Ψ (eq. 6) from measured data, rows ``start … N-1``."""
        xa, ya = self._prepare(x, y)
        self._check_length(len(ya))
        S = signal_matrix(ya, xa, self._table.shapes)
        return regressor_matrix(self._table, S, self.start)

    # ------------------------------------------------------------------ simulation
    def predict(self, x: ArrayLike, y: ArrayLike) -> np.ndarray:
        """One-step-ahead prediction ŷ_k from measured y and x.

        Returns an array of the same length as ``y``; its first ``start`` samples are the
        measured ones. Noise terms, if any, use the recursively computed residuals.
        """
        xa, ya = self._prepare(x, y)
        self._check_length(len(ya))
        S = signal_matrix(ya, xa, self._table.shapes)
        if self.has_noise_terms:
            t = self._table
            return one_step_noise_kernel(
                S, self.start, t.arrays, self.coefficients, t.layout.noise
            )
        yhat = ya.copy()
        yhat[self.start :] = regressor_matrix(self._table, S, self.start) @ self.coefficients
        return yhat

    def free_run(
        self,
        x: ArrayLike,
        y_initial: ArrayLike | None = None,
        *,
        on_divergence: str = "raise",
        limit: float | None = None,
    ) -> np.ndarray:
        """Free-run (simulation) output: every output-derived signal comes from the simulation.

        Parameters
        ----------
        x : array_like, shape (N,) or (N, m)
            Input(s).
        y_initial : array_like, optional
            Initial conditions: the first ``start`` samples of the output (a longer array,
            e.g. the measured output, is accepted and only its first ``start`` samples are
            used). Default zeros.
        on_divergence : {"raise", "flag"}
            ``"raise"`` raises :class:`DivergenceError` naming the sample; ``"flag"`` returns
            the output with NaN from the diverging sample on (and sets ``last_divergence_``).
        limit : float, optional
            Magnitude beyond which the output counts as diverged (default
            ``1e6 · max(1, output scale)``, the scale stored at identification, else 1e12).

        Returns
        -------
        ndarray, shape (N,)
        """
        check_choice(on_divergence, "on_divergence", ("raise", "flag"))
        if self.has_noise_terms:
            model = self.process_model()
            y = model.free_run(x, y_initial, on_divergence=on_divergence, limit=limit)
            self.last_divergence_ = model.last_divergence_
            return y
        xa, _ = self._prepare(x, None)
        n = xa.shape[0]
        self._check_length(n)
        y0 = self._initial(y_initial, n)
        S = signal_matrix(y0, xa, self._table.shapes)
        t = self._table
        lim = self._limit(limit)
        lay = t.layout
        bad = free_run_kernel(
            S, self.start, n, t.arrays, self.coefficients, lay.sign_doutput, lay.sign_output, lim,
            t.shapes,
        )
        return self._finish(S[:, 0].copy(), bad, on_divergence, lim)

    def predict_n_steps(
        self, x: ArrayLike, y: ArrayLike, horizon: int, *, limit: float | None = None
    ) -> np.ndarray:
        """Block ``horizon``-step-ahead prediction.

        The output is simulated in blocks of ``horizon`` samples, each block restarting from
        the measured output (SysIdentPy's convention). ``horizon=1`` equals :meth:`predict`
        for models without noise terms; a horizon ≥ N equals :meth:`free_run`.
        """
        horizon = int(check_scalar(horizon, "horizon", integer=True, low=1))
        xa, ya = self._prepare(x, y)
        n = len(ya)
        self._check_length(n)
        model = self.process_model() if self.has_noise_terms else self
        Smeas = signal_matrix(ya, xa, model._table.shapes)
        S = Smeas.copy()
        t = model._table
        lay = t.layout
        lim = self._limit(limit)
        bad = n_step_kernel(
            S,
            Smeas,
            self.start,
            horizon,
            t.arrays,
            model.coefficients,
            lay.sign_doutput,
            lay.sign_output,
            self.start,
            lim,
            t.shapes,
        )
        return self._finish(S[:, 0].copy(), bad, "raise", lim)

    def _initial(self, y_initial: ArrayLike | None, n: int) -> np.ndarray:
        y0 = np.zeros(n)
        if y_initial is not None:
            yi = as_signal(y_initial, "y_initial", min_length=self.start)
            y0[: self.start] = yi[: self.start]
        return y0

    def _limit(self, limit: float | None) -> float:
        if limit is not None:
            return check_scalar(limit, "limit", positive=True)
        scale = self.metadata.get("output_scale")
        return 1e6 * max(1.0, float(scale)) if scale else 1e12

    def _finish(self, y: np.ndarray, bad: int, on_divergence: str, lim: float) -> np.ndarray:
        self.last_divergence_ = None if bad < 0 else int(bad)
        if bad < 0:
            return y
        if on_divergence == "raise":
            raise DivergenceError(
                f"simulation diverged at sample {bad} (|y| exceeded {lim:g} or became NaN)",
                sample=int(bad),
            )
        y[bad:] = np.nan
        return y

    # ------------------------------------------------------------------ plant view
    def as_plant(self, y_initial: ArrayLike | None = None, *, fs: float = 1.0) -> NARXPlant:
        """This (single-input) model as a :class:`~hystnarx.plants.base.Plant`."""
        return NARXPlant(self, y_initial, fs=fs)

    # ------------------------------------------------------------------ printing
    def equation(self, style: str = "text", *, precision: int = 4) -> str:
        """The model as an equation, like eq. 13 (``style`` is ``"text"`` or ``"latex"``)."""
        check_choice(style, "style", ("text", "latex"))
        parts = []
        for i, (t, c) in enumerate(zip(self.terms, self.coefficients)):
            mag = f"{abs(c):.{precision}f}"
            body = t.latex() if style == "latex" else str(t)
            piece = (
                mag
                if t.is_constant
                else (f"{mag}\\,{body}" if style == "latex" else f"{mag}*{body}")
            )
            sign = "-" if c < 0 else "+"
            parts.append((f"-{piece}" if c < 0 else piece) if i == 0 else f" {sign} {piece}")
        lhs = "y_{k}" if style == "latex" else "y[k]"
        return f"{lhs} = " + "".join(parts)

    def summary(self) -> str:
        """A table of terms, coefficients and ERR (when known), like the paper's eq. 13."""
        width = max(len("term"), *(len(str(t)) for t in self.terms))
        head = f"{'term':<{width}}  {'coefficient':>14}"
        if self.err is not None:
            head += f"  {'ERR':>10}"
        lines = [
            f"PolynomialNARX: {self.n_terms} terms, {self.n_inputs} input(s), "
            f"max lag {self.max_lag}",
            head,
            "-" * len(head),
        ]
        for i, (t, c) in enumerate(zip(self.terms, self.coefficients)):
            row = f"{t!s:<{width}}  {c:>14.6g}"
            if self.err is not None:
                row += f"  {self.err[i]:>10.4g}"
            lines.append(row)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def __repr__(self) -> str:
        return (
            f"PolynomialNARX(n_terms={self.n_terms}, n_inputs={self.n_inputs}, "
            f"max_lag={self.max_lag})"
        )

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description (schema version :data:`SCHEMA_VERSION`)."""
        rows = []
        for i, (t, c) in enumerate(zip(self.terms, self.coefficients)):
            row: dict[str, Any] = {"term": str(t), "coefficient": float(c)}
            if self.err is not None:
                row["err"] = float(self.err[i])
            rows.append(row)
        return {
            "format": MODEL_FORMAT,
            "schema_version": SCHEMA_VERSION,
            "hystnarx_version": __version__,
            "n_inputs": self.n_inputs,
            "terms": rows,
            "metadata": self.metadata,
        }

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "model") -> PolynomialNARX:
        """Build a model from :meth:`to_dict` output, validating every field."""
        if not isinstance(data, dict):
            raise ModelFileError(f"{source}: expected a JSON object, got {type(data).__name__}")
        if data.get("format") != MODEL_FORMAT:
            raise ModelFileError(f"{source}: not a hystnarx model (format {data.get('format')!r})")
        version = data.get("schema_version")
        if not is_schema_version(version, SCHEMA_VERSION):
            raise ModelFileError(
                f"{source}: schema version {version!r} is not supported (this hystnarx reads "
                f"version {SCHEMA_VERSION})"
            )
        rows = data.get("terms")
        if not isinstance(rows, list) or not rows:
            raise ModelFileError(f"{source}: 'terms' must be a non-empty list")
        terms, coefs, errs = [], [], []
        for i, row in enumerate(rows):
            if not isinstance(row, dict) or "term" not in row or "coefficient" not in row:
                raise ModelFileError(f"{source}: terms[{i}] needs 'term' and 'coefficient'")
            c = row["coefficient"]
            if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c):
                raise ModelFileError(
                    f"{source}: terms[{i}] coefficient {c!r} is not a finite number"
                )
            if not isinstance(row["term"], str):
                raise ModelFileError(f"{source}: terms[{i}] term {row['term']!r} is not text")
            e = row.get("err")
            if e is not None and (isinstance(e, bool) or not isinstance(e, (int, float))
                                  or not math.isfinite(e)):
                raise ModelFileError(f"{source}: terms[{i}] err {e!r} is not a finite number")
            terms.append(row["term"])
            coefs.append(float(c))
            errs.append(e)
        err = None if any(e is None for e in errs) else errs
        n_inputs = data.get("n_inputs")
        if n_inputs is not None and (type(n_inputs) is not int or n_inputs < 1):
            raise ModelFileError(f"{source}: n_inputs {n_inputs!r} is not a positive integer")
        metadata = _checked_metadata(data.get("metadata"), source)
        try:
            return cls(terms, coefs, n_inputs=n_inputs, err=err, metadata=metadata)
        except (TermSyntaxError, InputError) as exc:
            raise ModelFileError(f"{source}: {exc}") from None
        except (ValueError, OverflowError) as exc:  # e.g. a lag of thousands of digits
            text = " ".join(str(exc).split(";")[0].split())
            raise ModelFileError(f"{source}: invalid model ({text})") from None
        except MemoryError:
            raise ModelFileError(f"{source}: the model is too large to build") from None

    def to_json(self) -> str:
        """The model as indented JSON text."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)

    def save(self, path: str | os.PathLike) -> None:
        """Write the model as JSON (atomically: no half-written file on failure)."""
        atomic_write_text(path, self.to_json() + "\n", name="path")

    @classmethod
    def load(cls, path: str | os.PathLike) -> PolynomialNARX:
        """Read and validate a model saved by :meth:`save`.

        Raises
        ------
        ModelFileError
            Missing, truncated or malformed file, or an unsupported schema version.
        InputError
            ``path`` is not a path (str or os.PathLike).
        """
        if not isinstance(path, (str, os.PathLike)):
            raise InputError("path", f"must be a file path (str or os.PathLike), got "
                                     f"{type(path).__name__}")
        p = os.fspath(path)
        data = read_json(p)
        return cls.from_dict(data, source=p)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PolynomialNARX):
            return NotImplemented
        return (
            self.terms == other.terms
            and self.n_inputs == other.n_inputs
            and np.array_equal(self.coefficients, other.coefficients)
        )

    __hash__ = None  # type: ignore[assignment]


def _checked_metadata(metadata: Any, source: str) -> dict[str, Any]:
    """The ``metadata`` object of a model file, with the fields hystnarx reads checked."""
    if metadata is None:
        return {}
    if not isinstance(metadata, dict):
        raise ModelFileError(f"{source}: 'metadata' must be a JSON object, got "
                             f"{type(metadata).__name__}")
    scale = metadata.get("output_scale")
    if scale is not None and (isinstance(scale, bool) or not isinstance(scale, (int, float))
                              or not 0 <= scale <= 1e12):
        # it sets the divergence limit of free-run simulation (1e6 x scale)
        raise ModelFileError(f"{source}: metadata.output_scale {scale!r} is not a number "
                             "between 0 and 1e12")
    return metadata


def _is_noise(t: Term) -> bool:
    return any(f.signal.kind == Kind.NOISE for f in t.factors)


class NARXPlant(Plant):
    """A single-input :class:`PolynomialNARX` as a plant (online and compiled stepping).

    ``step(u_k)`` returns ``y_{k+1}`` computed from the model's history, so that a model can
    stand in for the real plant in closed-loop simulations (issue: eq. 13 as the plant).

    Parameters
    ----------
    model : PolynomialNARX
        A single-input model whose input terms all have lag ≥ 1.
    y_initial : array_like, optional
        The output history before the first step (``max_lag`` samples, oldest first);
        default zeros. The input history starts at zero.
    fs : float
        Sample rate in Hz (for time axes only).
    """

    def __init__(
        self, model: PolynomialNARX, y_initial: ArrayLike | None = None, *, fs: float = 1.0
    ) -> None:
        super().__init__()
        if model.n_inputs != 1:
            raise InputError("model", f"a plant needs a single-input model, got {model.n_inputs}")
        if any(f.lag == 0 for t in model.terms for f in t.factors):
            raise InputError("model", "terms with lag 0 (direct feedthrough) cannot run as a plant")
        self.model = model.process_model() if model.has_noise_terms else model
        self.fs = check_scalar(fs, "fs", positive=True)
        L = self.model.start
        hist = np.zeros(L)
        if y_initial is not None:
            yi = as_signal(y_initial, "y_initial", min_length=L)
            hist = yi[-L:].copy()
        self._hist = hist
        self._params = pack_model(self.model.lowered())

    def simulate(self, u: ArrayLike) -> np.ndarray:
        """As :meth:`Plant.simulate`, but a diverging model raises like :meth:`free_run`.

        Raises
        ------
        DivergenceError
            At the first sample whose output exceeds the model's divergence limit
            (:meth:`PolynomialNARX.free_run`'s ``limit`` default) or is not finite.
        """
        y = super().simulate(u)
        self._check_divergence(y, 0)
        return y

    def _check_divergence(self, y: np.ndarray, offset: int) -> None:
        lim = self.model._limit(None)
        bad = ~(np.abs(y) <= lim)
        if bad.any():
            k = offset + int(np.argmax(bad))
            raise DivergenceError(
                f"plant simulation diverged at sample {k} (|y| exceeded {lim:g} or became "
                "NaN)", sample=k)

    def compiled(self) -> CompiledPlant:
        """Compiled step over a packed copy of the model (see :func:`narx_step`)."""
        state = plant_state(self.model.lowered(), self._hist)
        step = narx_step_operators if self.model.has_operators else narx_step
        return CompiledPlant(step, self._params, state, float(self._hist[-1]))


def load_model(path: str | os.PathLike) -> PolynomialNARX:
    """Read a model file (see :meth:`PolynomialNARX.load`)."""
    return PolynomialNARX.load(path)


def paper_model() -> PolynomialNARX:
    """The model identified in the paper, eq. 13 (x2 = sign(Δx1), x3 = sign(Δy))."""
    return PolynomialNARX(
        [
            "y[k-1]",
            "x1[k-1]",
            "sign(dx1[k-1])",
            "sign(dy[k-1])",
            "y[k-1]*sign(dy[k-1])",
            "y[k-1]*sign(dx1[k-1])*sign(dy[k-1])",
        ],
        [0.3790, 0.2721, 0.2166, 0.4874, -0.0574, -0.2749],
        metadata={"source": "Pereira et al. 2019, eq. 13"},
    )


def textbook_model() -> PolynomialNARX:
    """``y_k = 0.8 y_{k−1} + 0.4 sign(Δx_{k−1}) + 0.2 x_{k−1}`` (docs/analysis.md): ȳ = x̄ ± 2."""
    return PolynomialNARX(["y[k-1]", "sign(dx1[k-1])", "x1[k-1]"], [0.8, 0.4, 0.2])
