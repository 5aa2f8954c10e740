"""Consistency of a set's single-frame fixes with their covariance: NEES against the χ²(3) distribution.

Reads a ``fixes`` table (results/S/fixes.parquet, docs/tables.md) whose rows carry the truth
(``expected_*_km``) and the 3×3 covariance (``cov_*_km2``); leaves out the images named in a faults CSV
(an ``image`` column, e.g. catalogs/aster_cruise/faults.csv). Prints, per method, the number of fixes, the
median error and σ (√trace/√3 per axis), the NEES = eᵀ C⁻¹ e median (χ²(3): 2.37), its mean (3), the
fraction inside χ²(3)'s 95 % and 99.73 % quantiles, and the per-axis RMS of the error over σ along the
covariance's principal axes (1 when honest).

    python benchmarks/bench_fix_nees.py results/aster_cruise_synth/fixes.parquet [--faults catalogs/aster_cruise/faults.csv]
"""

import argparse

import numpy as np
import pandas as pd
from scipy.stats import chi2

COV = ("cov_xx_km2", "cov_xy_km2", "cov_xz_km2", "cov_yy_km2", "cov_yz_km2", "cov_zz_km2")


def nees_table(fixes: pd.DataFrame) -> pd.DataFrame:
    """One row per fix with a finite estimate, truth and covariance: error km, NEES, whitened errors."""
    rows = []
    for _, fix in fixes.iterrows():
        values = [fix.get(c) for c in ("x_km", "y_km", "z_km", "expected_x_km", "expected_y_km", "expected_z_km",
                                       *COV)]
        if not all(v is not None and np.isfinite(float(v)) for v in values):
            continue
        error = np.array(values[:3], float) - np.array(values[3:6], float)
        xx, xy, xz, yy, yz, zz = (float(v) for v in values[6:])
        cov = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        eigenvalues, vectors = np.linalg.eigh(cov)
        whitened = (vectors.T @ error) / np.sqrt(eigenvalues)
        rows.append({"image": fix["image"], "method": fix["method"], "error_km": float(np.linalg.norm(error)),
                     "sigma_km": float(np.sqrt(np.trace(cov) / 3)), "nees": float(whitened @ whitened),
                     "w0": whitened[0], "w1": whitened[1], "w2": whitened[2]})
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fixes")
    parser.add_argument("--faults", help="CSV with an image column: those images are left out")
    args = parser.parse_args()
    fixes = pd.read_parquet(args.fixes)
    skip = set(pd.read_csv(args.faults, comment="#")["image"]) if args.faults else set()
    table = nees_table(fixes[~fixes["image"].isin(skip)])
    print(f"{args.fixes}: {len(fixes)} rows, {len(skip)} fault images left out, {len(table)} fixes with truth")
    for method, group in table.groupby("method"):
        nees = group["nees"].to_numpy()
        whitened = group[["w0", "w1", "w2"]].to_numpy()
        print(f"{method}: {len(group)} fixes; error median {group['error_km'].median():.4g} km, sigma per axis median "
              f"{group['sigma_km'].median():.4g} km; NEES median {np.median(nees):.2f} (chi2(3) 2.37), mean "
              f"{nees.mean():.2f} (3), within 95 % {np.mean(nees <= chi2.ppf(0.95, 3)):.0%}, within 99.73 % "
              f"{np.mean(nees <= chi2.ppf(0.9973, 3)):.0%}; whitened RMS per principal axis (smallest sigma first) "
              f"{', '.join(f'{v:.2f}' for v in np.sqrt(np.mean(whitened ** 2, axis=0)))}")


if __name__ == "__main__":
    main()
