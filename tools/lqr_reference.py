#!/usr/bin/env python3
"""Reference LQR gains for core/tests/lqr_reference.rs, from an independent solver.

Builds A5, B5 of the paper's eq (11) for a few vessels, solves the continuous algebraic Riccati
equation A^T P + P A - P B R^-1 B^T P + Q = 0 with scipy.linalg.solve_continuous_are (a QZ /
generalised Schur method, independent of the Rust matrix-sign solver), and writes
core/tests/fixtures/lqr_reference.json with K5 = R^-1 B5^T P5 and P5 (row-major lists).

Usage: python3 tools/lqr_reference.py [OUT.json]   (needs numpy and scipy)
"""
import json
import pathlib
import sys

import numpy as np
import scipy
import scipy.linalg

KEYS = ["a11", "a22", "a23", "a32", "a33", "b1", "b2", "b3", "m11", "m22", "m33"]

CASES = [
    {
        # VesselParams::paper() and LqrWeights::paper(): Section 5 of the paper.
        "name": "paper",
        "vessel": dict(a11=-0.10, a22=-0.17, a23=0.0, a32=0.0, a33=-0.50, b1=0.20, b2=0.11,
                       b3=-0.18, m11=145.0, m22=209.0, m33=163.0),
        "q": [1.0, 0.0, 1.0, 1.0, 10.0],
        "r": [10.0, 10.0],
    },
    {
        # Sway-yaw coupling (fore-aft asymmetry), every state weighted.
        "name": "coupled_all_q",
        "vessel": dict(a11=-0.08, a22=-0.25, a23=0.06, a32=-0.04, a33=-0.60, b1=0.18, b2=0.12,
                       b3=-0.20, m11=150.0, m22=220.0, m33=170.0),
        "q": [2.0, 0.5, 1.5, 3.0, 8.0],
        "r": [5.0, 20.0],
    },
    {
        # Stiff-ish: time constants from 0.1 s to 50 s, weights spanning 7 decades.
        "name": "stiff",
        "vessel": dict(a11=-0.02, a22=-2.0, a23=0.5, a32=-1.5, a33=-8.0, b1=0.05, b2=0.9,
                       b3=-2.5, m11=400.0, m22=650.0, m33=900.0),
        "q": [1e-3, 1e-2, 1e-1, 10.0, 1e4],
        "r": [1e-2, 1e2],
    },
    {
        # Open-loop unstable sway-yaw (a22 > 0, det of the 2x2 block < 0): the stabilising
        # solution is not the only one.
        "name": "unstable_coupled",
        "vessel": dict(a11=-0.15, a22=0.05, a23=0.30, a32=0.20, a33=-0.40, b1=0.25, b2=0.15,
                       b3=-0.10, m11=120.0, m22=180.0, m33=140.0),
        "q": [1.0, 1.0, 0.0, 2.0, 5.0],
        "r": [1.0, 3.0],
    },
    {
        # Deliberately ill-conditioned: as above but with b2, b3 such that the unstable sway-yaw
        # mode is nearly uncontrollable (det [b, A b] of the 2x2 block is -7e-5), so the gains
        # are large (~1e3) and both solvers lose digits (relative residual ~1e-11).
        "name": "near_uncontrollable",
        "vessel": dict(a11=-0.15, a22=0.05, a23=0.30, a32=0.20, a33=-0.40, b1=0.25, b2=0.08,
                       b3=-0.15, m11=120.0, m22=180.0, m33=140.0),
        "q": [1.0, 1.0, 0.0, 2.0, 5.0],
        "r": [1.0, 3.0],
    },
]


def a5_b5(v):
    a = np.zeros((5, 5))
    a[0, 0] = v["a11"]
    a[1, 1], a[1, 2] = v["a22"], v["a23"]
    a[2, 1], a[2, 2] = v["a32"], v["a33"]
    a[3, 0] = 1.0  # z1_dot = u
    a[4, 2] = 1.0  # psi_dot = r
    b = np.zeros((5, 2))
    b[0, 0], b[1, 1], b[2, 1] = v["b1"], v["b2"], v["b3"]
    return a, b


def solve(case):
    a, b = a5_b5(case["vessel"])
    q, r = np.diag(case["q"]), np.diag(case["r"])
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    p = 0.5 * (p + p.T)
    k = np.linalg.solve(r, b.T @ p)
    res = a.T @ p + p @ a - p @ b @ np.linalg.solve(r, b.T @ p) + q
    scale = 2 * np.linalg.norm(a.T @ p) + np.linalg.norm(p @ b @ k) + np.linalg.norm(q)
    eig = np.linalg.eigvals(a - b @ k)
    assert eig.real.max() < 0, case["name"]
    return {
        "name": case["name"],
        "vessel": {key: case["vessel"][key] for key in KEYS},
        "q": case["q"],
        "r": case["r"],
        "k5": k.tolist(),
        "p5": p.tolist(),
        "scipy_relative_residual": float(np.linalg.norm(res) / scale),
        "closed_loop_max_re": float(eig.real.max()),
    }


def main():
    root = pathlib.Path(__file__).resolve().parent.parent
    out = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else \
        root / "core" / "tests" / "fixtures" / "lqr_reference.json"
    doc = {
        "generator": "tools/lqr_reference.py (scipy.linalg.solve_continuous_are)",
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "layout": "k5 is 2x5 and p5 5x5, row-major, over x5 = [u, v, r, z1, psi]",
        "cases": [solve(c) for c in CASES],
    }
    out.write_text(json.dumps(doc, indent=1) + "\n")
    for c in doc["cases"]:
        print(c["name"], "residual", c["scipy_relative_residual"], "max Re", c["closed_loop_max_re"])


if __name__ == "__main__":
    main()
