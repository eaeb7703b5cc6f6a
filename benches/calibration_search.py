"""The calibration's search on the tests' lab take: a blind fit (the default 16 starts), the
same with the per-setting search switched off (joint random starts only), and a fit started at
the truth, per seed; how far each blind fit's bending vectors are from the truth-started fit's,
and their RMS z against the truth (the fit's error minus the truth over its standard error).

    python benches/calibration_search.py [--variant fast|lab] [--seeds 1-10]

``fast``: linear springs, light plates, the tendon force measured, the body's axes known (the
variant the tests run); ``lab``: the take as a lab has it (a polynomial law, 4 mm / 58 g plates
under gravity, the body's axes free, no force). Prints one line per seed; times are this
machine's, with whatever else runs on it.
"""

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import stiffarm
from stiffarm.calibration import _search

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from experiment import bending_vectors  # noqa: E402
from lab_scenario import FREE, lab_take  # noqa: E402


def _take(seed, variant):
    if variant == "lab":
        take = lab_take(seed)
        return take, FREE, None
    take = lab_take(seed, law=None, heavy=False, force_n=0.02)
    held = {"marker_rotation": take.truth()["marker_rotation"]}
    return take, tuple(name for name in FREE if name != "marker_rotation"), held


def _gap(take, a, b):
    return max(
        float(np.abs(bending_vectors(take.arm, a[s]) - bending_vectors(take.arm, b[s])).max())
        for s in range(len(take.data))
    )


def _rms_z(take, fit):
    """RMS over every setting's bending components of (fit - truth) / the fit's standard
    error, and how many components the fit could not identify."""
    true = [bending_vectors(take.arm, ring) for ring in take.stiffness]
    z, missing = [], 0
    for s, vectors in enumerate(true):
        for i, vector in enumerate(vectors):
            for axis, label in enumerate("xy"):
                try:
                    item = fit.uncertainty.combination(f"bending_vector[{s}, {i}].{label}")
                except KeyError:
                    missing += 1
                    continue
                z.append((item.value - vector[axis]) / item.stderr)
    return float(np.sqrt(np.mean(np.square(z)))) if z else float("nan"), missing


def run(seed, variant, joint):
    take, free, held = _take(seed, variant)
    keywords = dict(free=free, sigma=take.sigma, gravity=take.gravity, progress=False)

    def fit(**options):
        begin = time.perf_counter()
        result = stiffarm.calibrate(take.arm, take.data, 0.2, 4.0, **keywords, **options)
        return result, time.perf_counter() - begin

    blind, blind_time = fit(seed=seed, initial=held)
    truth, truth_time = fit(initial=take.truth(), n_starts=1)
    z, missing = _rms_z(take, blind)
    line = (
        f"seed {seed} {variant}: blind {blind.cost:.1f} ({blind_time:.0f} s, {blind.status}, "
        f"{len(blind.basins)} basins) from the truth {truth.cost:.1f} ({truth_time:.0f} s), "
        f"bending gap {_gap(take, blind.stiffness, truth.stiffness):.2f}, bending RMS z "
        f"{z:.2f}" + (f" ({missing} not identifiable)" if missing else "")
    )
    if joint:
        real = _search._by_setting_search
        _search._by_setting_search = lambda problem, n_starts: False
        try:
            alone, alone_time = fit(seed=seed, initial=held)
        finally:
            _search._by_setting_search = real
        line += (
            f" | joint starts only {alone.cost:.1f} ({alone_time:.0f} s), bending gap "
            f"{_gap(take, alone.stiffness, truth.stiffness):.2f}"
        )
    print(line, flush=True)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--variant", choices=("fast", "lab"), default="fast")
    parser.add_argument("--seeds", default="1-10")
    parser.add_argument("--no-joint", action="store_true", help="skip the joint-only fit")
    args = parser.parse_args()
    first, _, last = args.seeds.partition("-")
    warnings.simplefilter("ignore")
    for seed in range(int(first), int(last or first) + 1):
        run(seed, args.variant, not args.no_joint)


if __name__ == "__main__":
    main()
