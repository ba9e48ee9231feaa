"""Shot recall benchmark: ESM against OpenCV's ECC on the same image pairs, and recall in the sim.

Part ``align`` (no simulator): synthetic warps of scikit-image's photographs with known
homographies (``services.shots.synthetic``). Every method gets the same pairs, the same template,
the same three-level pyramid and the same start (the template where it was in the reference).

* ``basin`` rows: convergence rate against the initial displacement, each pair drawn uniformly
  within ``f`` × (20 px, 10°, 10 % scale) plus a small perspective term, for f = 0.25 … 1;
  converged means a final image error below 0.5 px RMS over the template.
* ``matched`` rows: at equal final error. One pyramid level, tracking-size displacements; for each
  pair and method the fewest iterations that bring the error under ``MATCH_PX``, and the CPU time
  of a run of exactly that many iterations (ECC with a negative epsilon runs exactly ``count``).
* ``speed`` rows: one level, 200×200 template, each method's own stopping rule: alignments per
  second of one core (CPU time, single-threaded numpy and OpenCV).

Part ``recall`` runs the pybullet studio (``robot_sim``) with a perturbed robot model; see
``recall_main``.

Seeds: the tuning set (seeds from ``TUNING_SEED``) chose ESM's tolerance and selection fraction
and ECC's smoothing and epsilon; the reported figures come from the reporting set (seeds from 0),
which tuning never saw.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from bench import common

TUNING_SEED = 1000
# Final image error (px RMS over the template) below which an alignment has converged.
CONVERGED_PX = 0.5
# Equal final error for the matched comparison (px RMS over the template).
MATCH_PX = 0.05
# Most iterations the matched comparison allows either method.
MATCH_MAX_ITER = 60
# Tracking-size displacement for the one-level rows: (px, deg, scale).
TRACKING = (4.0, 2.0, 0.02)
FRACTIONS = (0.25, 0.5, 0.75, 1.0)


@dataclass(frozen=True)
class Method:
    name: str
    run: Callable[..., Any]       # (template, image, levels) -> Alignment
    reports_iterations: bool


def _methods(levels: int):
    from services.shots import esm

    def e(select=None, robust=None):
        p = esm.EsmParams(levels=levels, select=select, robust=robust)
        return lambda tpl, img: esm.align(tpl, img, None, p)

    def c(gauss):
        return lambda tpl, img: esm.ecc_align(tpl, img, None, levels=levels, max_iter=ECC_MAX_ITER, eps=ECC_EPS,
                                              gauss=gauss)

    return [
        Method("esm", e(), True),
        Method("esm_select_mean", e("mean"), True),
        Method("esm_select_template", e("template"), True),
        Method("ecc", c(ECC_GAUSS), False),
    ]


# ECC's settings, chosen on the tuning set: no smoothing converged as often as the 5-pixel
# kernel and ended more accurate; epsilon is OpenCV's usual order for a converged correlation.
ECC_GAUSS = 1
ECC_EPS = 1e-6
ECC_MAX_ITER = 50


def _pairs(photos, per_photo: int, seed0: int, limit):
    from services.shots.synthetic import photo, random_pair

    out = []
    for j, name in enumerate(photos):
        ref = photo(name)
        rng = np.random.default_rng(seed0 + 7919 * j)
        out.extend(random_pair(rng, name, limit=limit, reference=ref) for _ in range(per_photo))
    return out


def _cpu(fn):
    t = time.process_time()
    out = fn()
    return out, (time.process_time() - t) * 1000.0


def _template_cache():
    from services.shots import esm

    cache: dict = {}

    def get(pair, levels):
        key = (pair.image, pair.region, levels)
        if key not in cache:
            cache[key] = esm.make_template(pair.reference, pair.region, levels=levels)
        return cache[key]
    return get


def basin_rows(photos, per_photo: int, seed0: int, set_name: str) -> list[dict]:
    from services.shots import esm
    from services.shots.synthetic import Displacement

    tpl_of = _template_cache()
    rows = []
    for f in FRACTIONS:
        limit = Displacement(20.0 * f, 10.0 * f, 0.10 * f)
        pairs = _pairs(photos, per_photo, seed0 + int(f * 100), limit)
        for m in _methods(3):
            errs, ms, its = [], [], []
            for p in pairs:
                tpl = tpl_of(p, 3)
                a, dt = _cpu(lambda: m.run(tpl, p.current))
                errs.append(esm.grid_rms(a.G, p.G_true, p.region[2], p.region[3]))
                ms.append(dt)
                its.append(a.iterations)
            k = int(sum(e < CONVERGED_PX for e in errs))
            lo, hi = common.wilson(k, len(pairs))
            start = [esm.grid_rms(p.G_ref, p.G_true, p.region[2], p.region[3]) for p in pairs]
            rows.append({
                "part": "align", "kind": "basin", "method": m.name, "scenario_set": set_name, "levels": 3,
                "limit_px": limit.shift_px, "limit_deg": limit.rot_deg, "limit_scale": limit.scale,
                "start_err_px_median": float(np.median(start)), "trials": len(pairs), "converged": k,
                "success_rate": k / len(pairs), "success_ci95_low": lo, "success_ci95_high": hi,
                "image_err_px_rms_median": float(np.median(errs)),
                "iterations_median": float(np.median(its)) if m.reports_iterations else None,
                "ms_per_alignment": float(np.median(ms)),
            })
    return rows


def _esm_iters_to(tpl, p, target, select=None):
    from services.shots import esm

    prm = esm.EsmParams(levels=1, max_iter=MATCH_MAX_ITER, tol_px=1e-6, select=select)
    a = esm.align(tpl, p.current, None, prm, keep_history=True)
    for k, G in enumerate(a.history, 1):
        if esm.grid_rms(G, p.G_true, p.region[2], p.region[3]) <= target:
            return k
    return None


def _ecc_err(tpl, p, k):
    from services.shots import esm

    a = esm.ecc_align(tpl, p.current, None, levels=1, max_iter=k, eps=-1.0, gauss=ECC_GAUSS)
    return esm.grid_rms(a.G, p.G_true, p.region[2], p.region[3]) if a.converged else float("inf")


def _ecc_iters_to(tpl, p, target):
    """Fewest exact-count ECC iterations reaching ``target`` (doubling, then bisection)."""
    hi = 1
    while _ecc_err(tpl, p, hi) > target:
        if hi >= MATCH_MAX_ITER:
            return None
        hi = min(MATCH_MAX_ITER, hi * 2)
    lo = hi // 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if _ecc_err(tpl, p, mid) <= target:
            hi = mid
        else:
            lo = mid
    return hi


def _best_cpu(fn, repeats: int = 3) -> float:
    return min(_cpu(fn)[1] for _ in range(repeats))


def matched_rows(photos, per_photo: int, seed0: int, set_name: str) -> list[dict]:
    from services.shots import esm
    from services.shots.synthetic import Displacement

    tpl_of = _template_cache()
    pairs = _pairs(photos, per_photo, seed0 + 17, Displacement(*TRACKING))
    res = {"esm": ([], []), "esm_select_mean": ([], []), "ecc": ([], [])}
    for p in pairs:
        tpl = tpl_of(p, 1)
        for name in res:
            if name == "ecc":
                k = _ecc_iters_to(tpl, p, MATCH_PX)
                run = (lambda k=k: esm.ecc_align(tpl, p.current, None, levels=1, max_iter=k, eps=-1.0,
                                                 gauss=ECC_GAUSS))
            else:
                sel = "mean" if name == "esm_select_mean" else None
                k = _esm_iters_to(tpl, p, MATCH_PX, sel)
                prm = esm.EsmParams(levels=1, max_iter=k or 1, tol_px=1e-6, select=sel)
                run = (lambda prm=prm: esm.align(tpl, p.current, None, prm))
            res[name][0].append(k)
            res[name][1].append(_best_cpu(run) if k is not None else None)
    rows = []
    both = [i for i in range(len(pairs)) if all(res[n][0][i] is not None for n in res)]
    for name, (its, ms) in res.items():
        reached = [i for i, k in enumerate(its) if k is not None]
        rows.append({
            "part": "align", "kind": "matched", "method": name, "scenario_set": set_name, "levels": 1,
            "limit_px": TRACKING[0], "limit_deg": TRACKING[1], "limit_scale": TRACKING[2],
            "target_err_px": MATCH_PX, "trials": len(pairs), "reached": len(reached), "paired": len(both),
            "iterations_median": float(np.median([its[i] for i in both])) if both else None,
            "ms_per_alignment": float(np.median([ms[i] for i in both])) if both else None,
        })
    if both:
        wins_it = sum(res["esm"][0][i] < res["ecc"][0][i] for i in both)
        wins_ms = sum(res["esm"][1][i] < res["ecc"][1][i] for i in both)
        for r in rows:
            if r["method"] == "esm":
                r["fewer_iterations_than_ecc"] = wins_it
                r["less_time_than_ecc"] = wins_ms
    return rows


def speed_rows(photos, per_photo: int, seed0: int, set_name: str) -> list[dict]:
    from services.shots import esm
    from services.shots.synthetic import Displacement

    tpl_of = _template_cache()
    pairs = _pairs(photos, per_photo, seed0 + 29, Displacement(*TRACKING))
    rows = []
    for m in _methods(1):
        ms, errs, its = [], [], []
        for p in pairs:
            tpl = tpl_of(p, 1)
            a = m.run(tpl, p.current)
            ms.append(_best_cpu(lambda: m.run(tpl, p.current)))
            errs.append(esm.grid_rms(a.G, p.G_true, p.region[2], p.region[3]))
            its.append(a.iterations)
        k = int(sum(e < CONVERGED_PX for e in errs))
        med = float(np.median(ms))
        rows.append({
            "part": "align", "kind": "speed", "method": m.name, "scenario_set": set_name, "levels": 1,
            "template_px": 200, "trials": len(pairs), "success_rate": k / len(pairs),
            "image_err_px_rms_median": float(np.median(errs)),
            "iterations_median": float(np.median(its)) if m.reports_iterations else None,
            "ms_per_alignment": med, "alignments_per_s": 1000.0 / med,
        })
    return rows


def align_main(args) -> list[dict]:
    from services.shots.synthetic import PHOTOS

    common.single_thread()
    photos = PHOTOS[:2] if args.quick else PHOTOS
    per = 4 if args.quick else args.pairs
    seed0 = TUNING_SEED if args.set == "tuning" else 0
    rows = basin_rows(photos, per, seed0, args.set)
    rows += matched_rows(photos, max(2, per // 2), seed0, args.set)
    rows += speed_rows(photos, max(2, per // 2), seed0, args.set)
    return rows


BASIN_COLS = ["method", "limit_px", "limit_deg", "limit_scale", "start_err_px_median", "trials", "converged",
              "success_ci95_low", "success_ci95_high", "image_err_px_rms_median", "iterations_median",
              "ms_per_alignment"]
MATCHED_COLS = ["method", "target_err_px", "trials", "reached", "paired", "iterations_median", "ms_per_alignment",
                "fewer_iterations_than_ecc", "less_time_than_ecc"]
SPEED_COLS = ["method", "template_px", "trials", "success_rate", "image_err_px_rms_median", "iterations_median",
              "ms_per_alignment", "alignments_per_s"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench shot_recall", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="two photographs, four pairs each, few recall trials")
    ap.add_argument("--part", choices=("align", "recall", "all"), default="all")
    ap.add_argument("--set", choices=("tuning", "reporting"), default="reporting")
    ap.add_argument("--pairs", type=int, default=10, help="pairs per photograph and displacement size")
    ap.add_argument("--trials", type=int, default=100, help="recall trials per row in the recall world")
    ap.add_argument("--pybullet-trials", type=int, default=100, help="recall trials rendered by pybullet (0: none)")
    ap.add_argument("--out", type=Path, default=common.RESULTS)
    args = ap.parse_args(argv)
    rows: list[dict] = []
    if args.part in ("align", "all"):
        rows += align_main(args)
        print("ESM against ECC: convergence against the initial displacement (3-level pyramid, same pairs)")
        print(common.table([r for r in rows if r.get("kind") == "basin"], BASIN_COLS))
        print(f"\nAt equal final error ({MATCH_PX} px RMS), one level, same pairs (CPU ms of exactly that many"
              " iterations)")
        print(common.table([r for r in rows if r.get("kind") == "matched"], MATCHED_COLS))
        print("\nSpeed: one level, 200x200 template, each method's own stopping rule, one core (CPU time)")
        print(common.table([r for r in rows if r.get("kind") == "speed"], SPEED_COLS))
    if args.part in ("recall", "all"):
        from bench import shot_recall_sim

        rrows = shot_recall_sim.run(args)
        rows += rrows
        print("\nRecall in the sim with a perturbed robot model")
        print(common.table(rrows, shot_recall_sim.COLUMNS))
    path = common.write("shot_recall", rows, {"quick": args.quick, "set": args.set, "part": args.part,
                                              "pairs": args.pairs, "trials": args.trials,
                                              "pybullet_trials": args.pybullet_trials, "threads": 1},
                        out_dir=args.out)
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
