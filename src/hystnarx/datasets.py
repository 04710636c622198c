"""Loaders for public benchmark data sets (not shipped with the package).

Currently the Bouc–Wen hysteretic benchmark of Noël & Schoukens (2016): six MATLAB v5
files, each holding one ``(1, N)`` array, sampled at 750 Hz (force in N, displacement in m).
The files are looked up in a ``shared/data/boucwen`` folder beside the working copy; the
package itself never contains them.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DataFileError

__all__ = ["BOUCWEN_FILES", "BoucWenData", "find_boucwen_dir", "load_boucwen"]

#: file name -> (MATLAB variable, number of samples, sha256) of the official benchmark files
BOUCWEN_FILES: dict[str, tuple[str, int, str]] = {
    "uest_multisine.mat": (
        "u",
        32768,
        "d397884e6b68cad06c91a1ee98dd84949a94826f56c4907aa1908583dc5c9a60",
    ),
    "yest_multisine.mat": (
        "y",
        32768,
        "ae0c7c0df174b61d17517c7092bc2b7d2888a695dbd9bca9a63c7c9fc067f605",
    ),
    "uval_multisine.mat": (
        "uval_multisine",
        8192,
        "3eb9abc0aef66b97beaf003fbcb45b43a4e28d7e82db5bf8abc1c931b92106ed",
    ),
    "yval_multisine.mat": (
        "yval_multisine",
        8192,
        "05e462f7c508c26c8e69549e2b80ff5acea2828b399175c8bdd3fa70eb9905bc",
    ),
    "uval_sinesweep.mat": (
        "uval_sinesweep",
        153000,
        "fefd6c08bbf3b27f13f61a15ea0dd8c63211c5924e99f6ca43760d1f25ce9ed3",
    ),
    "yval_sinesweep.mat": (
        "yval_sinesweep",
        153000,
        "52b49f7ff62487bf75efbed95bf759b06d8bad1127a8e63bc242e119d72bc57b",
    ),
}

_RELATIVE = Path("..") / "shared" / "data" / "boucwen"
_REPO_MARKERS = ("pyproject.toml", ".git")


@dataclass(frozen=True)
class BoucWenData:
    """The Bouc–Wen benchmark records (read-only arrays, force in N, displacement in m).

    Attributes
    ----------
    u_est, y_est : ndarray, shape (32768,)
        Estimation data: 4 periods of a 5–150 Hz random-phase multisine (RMS 50 N); the
        output carries band-limited measurement noise (about 40 dB SNR).
    u_val_multisine, y_val_multisine : ndarray, shape (8192,)
        Test set 1: one steady-state multisine period, noise-free output.
    u_val_sweep, y_val_sweep : ndarray, shape (153000,)
        Test set 2: 40 N sine sweep, 18 → 52 Hz at 10 Hz/min, from rest, noise-free output.
    fs : float
        Sample rate in Hz (750).
    source : Path
        Folder the files were read from.
    """

    u_est: np.ndarray
    y_est: np.ndarray
    u_val_multisine: np.ndarray
    y_val_multisine: np.ndarray
    u_val_sweep: np.ndarray
    y_val_sweep: np.ndarray
    fs: float = 750.0
    source: Path = Path(".")


def _candidates() -> list[Path]:
    cwd = Path.cwd().resolve()
    out = [cwd / _RELATIVE]
    for folder in (cwd, *cwd.parents):
        if any((folder / m).exists() for m in _REPO_MARKERS):
            out.append(folder / _RELATIVE)
            break
    seen: list[Path] = []
    for p in out:
        p = p.resolve()
        if p not in seen:
            seen.append(p)
    return seen


def find_boucwen_dir() -> Path:
    """Locate the benchmark folder ``../shared/data/boucwen``.

    Looked up relative to the current directory, then relative to the repository root
    (the first folder holding ``pyproject.toml`` or ``.git`` found walking up from the
    current directory).

    Raises
    ------
    DataFileError
        If none of the candidate folders exists.
    """
    tried = _candidates()
    for p in tried:
        if p.is_dir():
            return p
    where = ", ".join(str(p) for p in tried)
    raise DataFileError(
        f"Bouc–Wen benchmark data not found (looked in {where}); the data are not shipped "
        "with hystnarx: download the six .mat files from nonlinearbenchmark.org and pass "
        "their folder as path"
    )


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _read_record(folder: Path, name: str, verify: bool) -> np.ndarray:
    from scipy.io import loadmat  # scipy.io is slow to import; only when needed

    var, n, digest = BOUCWEN_FILES[name]
    path = folder / name
    if not path.is_file():
        raise DataFileError(f"{path}: file missing (the Bouc–Wen benchmark needs {name})")
    if verify:
        got = _sha256(path)
        if got != digest:
            raise DataFileError(f"{path}: sha256 {got} differs from the official {digest}")
    try:
        mat = loadmat(os.fspath(path))
    except Exception as exc:  # scipy raises several types (even IndexError) on bad files
        raise DataFileError(f"{path}: not a readable MATLAB v5 file ({exc})") from None
    if var not in mat:
        found = sorted(k for k in mat if not k.startswith("__"))
        raise DataFileError(f"{path}: variable {var!r} missing (found {found})")
    arr = np.asarray(mat[var])
    if arr.dtype.kind not in "fiu" or arr.shape != (1, n):
        raise DataFileError(
            f"{path}: variable {var!r} has shape {arr.shape} and dtype {arr.dtype}, "
            f"expected a real (1, {n}) array"
        )
    arr = np.ascontiguousarray(arr.reshape(-1), dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        raise DataFileError(
            f"{path}: {var!r} has a non-finite value at sample {int(np.argmax(bad))}"
        )
    arr.flags.writeable = False
    return arr


def load_boucwen(path: str | os.PathLike | None = None, *, verify: bool = False) -> BoucWenData:
    """Read the Bouc–Wen hysteretic benchmark (Noël & Schoukens, 2016).

    Parameters
    ----------
    path : path-like, optional
        Folder holding the six official ``.mat`` files. Default: ``../shared/data/boucwen``
        relative to the current directory or to the repository root above it (see
        :func:`find_boucwen_dir`).
    verify : bool
        Check every file's sha256 against the official value (:data:`BOUCWEN_FILES`).

    Returns
    -------
    BoucWenData

    Raises
    ------
    DataFileError
        If the folder or a file is missing, unreadable, lacks its variable, has the wrong
        shape or non-finite values, or (``verify=True``) its checksum differs.
    """
    if path is None:
        folder = find_boucwen_dir()
    else:
        folder = Path(path)
        if not folder.is_dir():
            raise DataFileError(f"{folder}: no such folder (Bouc–Wen benchmark data)")
    verify = bool(verify)
    rec = {name: _read_record(folder, name, verify) for name in BOUCWEN_FILES}
    return BoucWenData(
        u_est=rec["uest_multisine.mat"],
        y_est=rec["yest_multisine.mat"],
        u_val_multisine=rec["uval_multisine.mat"],
        y_val_multisine=rec["yval_multisine.mat"],
        u_val_sweep=rec["uval_sinesweep.mat"],
        y_val_sweep=rec["yval_sinesweep.mat"],
        fs=750.0,
        source=folder.resolve(),
    )
