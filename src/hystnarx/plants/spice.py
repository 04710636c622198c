"""The reconstructed hysteretic circuit as a SPICE netlist, and an ngspice runner.

:func:`to_spice_netlist` writes the circuit of :mod:`hystnarx.plants.circuit` for a given
input record: a PWL voltage source reproducing the zero-order-held samples (each change
takes ``rise_time``), ``R1``–``L1`` into node ``v`` with ``C1``, the NIC as a behavioural
current source ``g(v)`` (the continuous piecewise-linear characteristic written with
``max()`` ramps), a unity-gain buffer (voltage-controlled voltage source) and the output
stage — the series ``R8``–``L2``–``C2`` when ``params.output_stage`` is ``None``, otherwise
a two-integrator realisation of ``H(s)`` with behavioural current sources into 1 F
capacitors. Initial conditions are those of :class:`~hystnarx.plants.circuit.
HystereticCircuit` (``.tran ... uic``). :func:`run_ngspice` runs ``ngspice -b`` in a
temporary directory and reads the ``wrdata`` output; :func:`simulate_spice` does both and
returns ``y`` at the sample instants with the :class:`~hystnarx.plants.base.Plant`
convention.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_signal, check_choice, check_scalar
from ..errors import ConvergenceError, HystnarxError, InputError
from .circuit import CircuitParameters, _initial_state

__all__ = ["NgspiceNotFoundError", "run_ngspice", "simulate_spice", "to_spice_netlist"]

_OUT = "hystnarx_out.txt"


class NgspiceNotFoundError(HystnarxError, RuntimeError):
    """The ``ngspice`` executable is not on the PATH."""


def _num(x: float) -> str:
    return f"{float(x):.15g}"


def _nic_expression(p: CircuitParameters) -> str:
    bps, slopes = p.breakpoints, p.slopes
    terms = [f"{_num(slopes[0])}*V(v)"]
    for b, g0, g1 in zip(bps, slopes[:-1], slopes[1:], strict=True):
        d = g1 - g0
        terms.append(f"({_num(d)})*(max(V(v)-({_num(b)}),0)-{_num(max(-b, 0.0))})")
    return " + ".join(terms)


def to_spice_netlist(
    params: CircuitParameters,
    u: ArrayLike,
    fs: float,
    *,
    initial: str = "lower",
    max_step: float | None = None,
    rise_time: float = 1e-9,
    reltol: float = 1e-6,
    title: str = "hystnarx reconstructed hysteretic circuit",
) -> str:
    """Netlist of the circuit driven by the zero-order-held input ``u``.

    Parameters
    ----------
    params : CircuitParameters
        Component values.
    u : array_like
        Input samples in V; ``u[k]`` is held on ``[k/fs, (k + 1)/fs)``.
    fs : float
        Sample rate in Hz.
    initial : {"lower", "upper", "origin"}
        Initial state (as :class:`~hystnarx.plants.circuit.HystereticCircuit`).
    max_step : float, optional
        Largest transient time step in s (default ``1/(20 fs)``).
    rise_time : float
        Duration of each input change in s (must be well below ``1/fs``).
    reltol : float
        SPICE ``reltol`` (``abstol``/``vntol`` are set to 1 pA / 1 nV).
    title : str
        First line of the netlist.

    Returns
    -------
    str
        The netlist, with a ``.control`` block writing ``v(y)`` and ``v(v)`` to
        ``hystnarx_out.txt`` in the working directory.
    """
    if not isinstance(params, CircuitParameters):
        raise InputError("params", f"must be CircuitParameters, got {type(params).__name__}")
    if params.topology != "nic":
        raise InputError("params", "SPICE export supports the NIC topology only "
                         f"(got the {params.topology} topology)")
    u = as_signal(u, "u")
    fs = check_scalar(fs, "fs", positive=True)
    ts = 1.0 / fs
    rise_time = check_scalar(rise_time, "rise_time", positive=True, high=0.01 * ts)
    max_step = ts / 20 if max_step is None else check_scalar(max_step, "max_step", positive=True)
    reltol = check_scalar(reltol, "reltol", positive=True, high=0.01)
    x0, _ = _initial_state(params, check_choice(initial, "initial", ("lower", "upper", "origin")))
    i1, v0, q0, r0 = (float(x) for x in x0)
    b1, b0, a1, a0 = params.output_coefficients
    w = math.sqrt(a0)

    pts = [f"0 {_num(u[0])}"]
    for k in range(1, u.size):
        t = k * ts
        pts.append(f"{_num(t)} {_num(u[k - 1])} {_num(t + rise_time)} {_num(u[k])}")
    t_end = u.size * ts
    pts.append(f"{_num(t_end)} {_num(u[-1])}")
    pwl = "\n".join("+ " + p for p in pts)

    lines = [
        f"* {title}",
        f"* R1={params.R1:g} R2={params.R2:g} R3={params.R3:g} R4={params.R4:g} "
        f"K={params.gain:.6g} E_sat={params.E_sat:g}",
        "VIN in 0 PWL(",
        pwl,
        "+ )",
        f"R1 in n1 {_num(params.R1)}",
        f"L1 n1 v {_num(params.L1)} IC={_num(i1)}",
        f"C1 v 0 {_num(params.C1)} IC={_num(v0)}",
        f"BNIC v 0 I={_nic_expression(params)}",
        "EBUF vb 0 v 0 1",
    ]
    if params.output_stage is None:
        i2 = r0 * params.C2 * w
        lines += [
            f"R8 vb n2 {_num(params.R8)}",
            f"L2 n2 y {_num(params.L2)} IC={_num(i2)}",
            f"C2 y 0 {_num(params.C2)} IC={_num(q0)}",
        ]
    else:
        lines += [
            f"CP1 p1 0 1 IC={_num(q0)}",
            f"CP2 p2 0 1 IC={_num(r0)}",
            "RP1 p1 0 1e15",
            "RP2 p2 0 1e15",
            f"BP1 0 p1 I={_num(w)}*V(p2)",
            f"BP2 0 p2 I={_num(w)}*V(vb)-{_num(a1)}*V(p2)-{_num(w)}*V(p1)",
            f"BY y 0 V={_num(b0 / a0)}*V(p1)+{_num(b1 * w / a0)}*V(p2)",
        ]
    lines += [
        f".options reltol={_num(reltol)} abstol=1e-12 vntol=1e-9 method=gear maxord=2",
        f".tran {_num(max_step)} {_num(t_end)} 0 {_num(max_step)} uic",
        ".control",
        "set wr_singlescale",
        "set wr_vecnames",
        "option numdgt=15",
        "run",
        f"wrdata {_OUT} v(y) v(v)",
        "quit",
        ".endc",
        ".end",
        "",
    ]
    return "\n".join(lines)


def run_ngspice(netlist: str, *, timeout: float = 600.0, executable: str = "ngspice") -> dict:
    """Run ``ngspice -b`` on ``netlist`` in a temporary directory; return the written vectors.

    Parameters
    ----------
    netlist : str
        A netlist whose ``.control`` block writes ``hystnarx_out.txt`` with ``wrdata``
        (as :func:`to_spice_netlist` does).
    timeout : float
        Seconds before ngspice is killed.
    executable : str
        Name or path of the ngspice binary.

    Returns
    -------
    dict of str to ndarray
        ``"time"`` (s) and one array per written vector (``"v(y)"``, ``"v(v)"``, in V).

    Raises
    ------
    NgspiceNotFoundError
        ngspice is not installed (``apt-get install ngspice``).
    ConvergenceError
        ngspice failed or wrote no output (its log is in the message).
    """
    if not isinstance(netlist, str) or not netlist.strip():
        raise InputError("netlist", "must be a non-empty string")
    exe = shutil.which(executable)
    if exe is None:
        raise NgspiceNotFoundError(
            f"{executable!r} not found on PATH; install ngspice (e.g. apt-get install ngspice)"
        )
    timeout = check_scalar(timeout, "timeout", positive=True)
    with tempfile.TemporaryDirectory(prefix="hystnarx_spice_") as tmp:
        cir = Path(tmp) / "circuit.cir"
        cir.write_text(netlist)
        try:
            proc = subprocess.run(
                [exe, "-b", str(cir)], cwd=tmp, capture_output=True, text=True, timeout=timeout
            )
        except subprocess.TimeoutExpired:
            raise ConvergenceError(f"ngspice did not finish within {timeout:g} s") from None
        out = Path(tmp) / _OUT
        if proc.returncode != 0 or not out.exists():
            log = (proc.stdout + proc.stderr)[-2000:]
            raise ConvergenceError(f"ngspice failed (exit {proc.returncode}):\n{log}")
        with out.open() as fh:
            header = fh.readline().split()
        data = np.loadtxt(out, skiprows=1, ndmin=2)
    if data.shape[1] != len(header):
        raise ConvergenceError(f"unexpected ngspice output columns {header}")
    result = {"time": data[:, 0]}
    for j, name in enumerate(header[1:], start=1):
        result[name] = data[:, j]
    return result


def simulate_spice(
    u: ArrayLike,
    params: CircuitParameters | None = None,
    *,
    fs: float = 800.0,
    initial: str = "lower",
    **netlist_options: float,
) -> np.ndarray:
    """``y`` at the sample instants from an ngspice transient (Plant convention, ``y[0]`` at
    ``t = 0``); ``netlist_options`` go to :func:`to_spice_netlist`."""
    p = CircuitParameters() if params is None else params
    u = as_signal(u, "u")
    net = to_spice_netlist(p, u, fs, initial=initial, **netlist_options)
    res = run_ngspice(net)
    t_k = np.arange(u.size) / float(fs)
    t, y = res["time"], res["v(y)"]
    # the PWL corners are breakpoints of ngspice's time grid: t_k are (nearly) grid points
    return np.interp(t_k, t, y)
