"""Constrained functional-map solve vs pyFM's FunctionalMapping.fit, same pair, same descriptors.

Prints, at ~500 / 2000 / 8000 remeshed vertices: solve time of ours (sampled entropy, the
default), ours with the exact entropy over all of Pi, pyFM's unconstrained fit (the faster of its
default and single-threaded BLAS), their ratios,
the 8000/2000 scaling, peak traced memory, and the geodesic error of each map against the
generator's ground truth. Run: .venv/bin/python benchmarks/bench_fmap.py [--sizes 500 2000 8000]
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from demo2robot.datasets.samples import blob_creature, correspondence_by_direction
from demo2robot.evaluation.metrics import geodesic_errors
from demo2robot.geometry.prepare import prepare_mesh
from demo2robot.geometry.spectral import spectral_basis
from demo2robot.geometry.descriptors import geometric_features
from demo2robot.matching.fmap import FmapConfig, entropy_samples_of, fit_functional_map
from demo2robot.matching.pointwise import spectral_nn

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


def timed(fn, repeats: int):
    """(best wall time over repeats, peak traced bytes of one run, result)."""
    best = np.inf
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return best, peak, result


def pyfm_fit(src, tgt, f, g, k):
    import pyFM.functional
    import pyFM.mesh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m1 = pyFM.mesh.TriMesh(src.vertices, src.faces)
        m2 = pyFM.mesh.TriMesh(tgt.vertices, tgt.faces)
        model = pyFM.functional.FunctionalMapping(m1, m2)
        model.preprocess(descr_type=None, k_process=max(k, 20))
        model.add_descriptors(f, g, normalize=True)
    return model, lambda: model.fit(K=(k, k))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 2000, 8000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-exact", action="store_true", help="skip the exact-entropy solve (slow at 8000)")
    args = parser.parse_args()

    A, B = blob_creature(1, subdivisions=5), blob_creature(2, subdivisions=5)
    truth = correspondence_by_direction(A, B)
    sample = np.random.default_rng(0).choice(len(truth), 300, replace=False)
    config = FmapConfig()
    rows = []
    for n in args.sizes:
        pa, pb = prepare_mesh(A.mesh, n), prepare_mesh(B.mesh, n)
        bs = spectral_basis(pa.mesh.vertices, pa.mesh.faces, 100)
        bt = spectral_basis(pb.mesh.vertices, pb.mesh.faces, 100)
        f, g = geometric_features(bs), geometric_features(bt)
        # per-mesh preprocessing, like the eigenbasis (and like pyFM's preprocess): not timed
        samples = entropy_samples_of(pa.mesh.vertices, config), entropy_samples_of(pb.mesh.vertices, config)

        def error_of(t2s_remeshed):
            t2s = pa.input_vertex[t2s_remeshed[pb.from_input]]
            return geodesic_errors(A.mesh.vertices, A.mesh.faces, t2s[sample], truth[sample]).mean()

        ours_t, ours_mem, ours = timed(lambda: fit_functional_map(bs, bt, f, g, config, *samples), args.repeats)
        row = dict(n=n, nv=(pa.mesh.n_vertices, pb.mesh.n_vertices), ours=ours_t, ours_mem=ours_mem,
                   ours_err=error_of(spectral_nn(ours.C, bs, bt)), ours_it=ours.iterations)
        if not args.no_exact:
            exact_cfg = config.model_copy(update={"entropy_samples": None})
            ex_t, ex_mem, exact = timed(lambda: fit_functional_map(bs, bt, f, g, exact_cfg), 1)
            row.update(exact=ex_t, exact_mem=ex_mem, exact_err=error_of(spectral_nn(exact.C, bs, bt)),
                       dC=float(np.linalg.norm(ours.C - exact.C) / np.linalg.norm(exact.C)))
        model, fit = pyfm_fit(pa.mesh, pb.mesh, f, g, config.k)
        py_t, py_mem, _ = timed(fit, args.repeats)
        with threadpool_limits(limits=1, user_api="blas"):  # pyFM at its best setting too
            py_t = min(py_t, timed(fit, args.repeats)[0])
        row.update(pyfm=py_t, pyfm_mem=py_mem, pyfm_err=error_of(model.get_p2p()))
        rows.append(row)
        print(f"n={n}: remeshed {row['nv']}, ours {ours_t:.3f} s ({ours.iterations} it), pyFM {py_t:.3f} s", flush=True)

    print("\n| vertices | ours (s) | pyFM fit (s) | ours / pyFM | exact entropy (s) | err ours | err exact | err pyFM | |C-C_exact|/|C_exact| | peak MB ours | peak MB exact |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ex = (f"{r['exact']:.2f}", f"{r['exact_err']:.4f}", f"{r['dC']:.3f}", f"{r['exact_mem'] / 2**20:.0f}") if "exact" in r else ("-",) * 4
        print(f"| {r['n']} ({r['nv'][0]}/{r['nv'][1]}) | {r['ours']:.3f} | {r['pyfm']:.3f} | {r['ours'] / r['pyfm']:.2f} | {ex[0]} | "
              f"{r['ours_err']:.4f} | {ex[1]} | {r['pyfm_err']:.4f} | {ex[2]} | {r['ours_mem'] / 2**20:.1f} | {ex[3]} |")
    by_n = {r["n"]: r for r in rows}
    if 2000 in by_n:
        print(f"\nratio ours/pyFM at 2000: {by_n[2000]['ours'] / by_n[2000]['pyfm']:.2f} (target <= 3)")
        if 8000 in by_n:
            print(f"ratio ours 8000/2000: {by_n[8000]['ours'] / by_n[2000]['ours']:.2f} (target <= 5)")
            print(f"peak traced memory at 8000: {by_n[8000]['ours_mem'] / 2**30:.3f} GB (target <= 4 GB)")
            if "exact" in by_n[8000]:
                print(f"  exact entropy at 8000: {by_n[8000]['exact_mem'] / 2**30:.3f} GB, {by_n[8000]['exact'] / by_n[2000]['exact']:.1f}x its 2000 time")


if __name__ == "__main__":
    main()
