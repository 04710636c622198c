"""Draw the bounding structure H of the paper's eq. 13 with a slow simulated loop inside it.

Run from the repository root::

    python docs/make_analysis_figure.py

Writes ``docs/figures/bounding_structure_eq13.png`` and prints the Lemma 7 report.
"""

from __future__ import annotations

import io
from pathlib import Path

from hystnarx.model import paper_model

from hystnarx._fileio import atomic_write_bytes
from hystnarx.analysis import bounding_structure, hysteresis_check, stability_interval

X_RANGE = (-2.0, 2.0)  # normalised input range
OUT = Path(__file__).resolve().parent / "figures" / "bounding_structure_eq13.png"


def main() -> None:
    model = paper_model()
    for interval in stability_interval(model).values():
        print(interval)
    check = hysteresis_check(model, X_RANGE, period=4000)
    print(check)
    h = bounding_structure(model, X_RANGE, n=201)
    ax = h.plot(
        loops=[(check.x_sim, check.y_sim)],
        loop_labels=["eq. 13 free run, slow triangle (4000 samples/cycle)"],
    )
    ax.set_title("Bounding structure H of eq. 13 (Def. 6) and a quasi-static loop")
    ax.annotate(
        "loading",
        xy=(1.0, h.loading[150, 0]),
        xytext=(0.2, 1.6),
        arrowprops={"arrowstyle": "->", "color": "#D55E00"},
        color="#D55E00",
    )
    ax.annotate(
        "unloading",
        xy=(-1.0, h.unloading[50, 0]),
        xytext=(-0.6, -1.6),
        arrowprops={"arrowstyle": "->", "color": "#0072B2"},
        color="#0072B2",
    )
    buf = io.BytesIO()
    ax.figure.savefig(buf, format="png", dpi=150)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(OUT, buf.getvalue())
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
