"""Benchmark runner: every method on every pair of a suite, scored as the paper scores DenseCorr3D.

Suites: `synthetic` (generated into the cache when missing), `densecorr3d` (a folder in that
layout) and a pair list. DenseCorr3D-style suites take all ordered pairs of test instances
within a category and report two scores: the headline without self-pairs (n(n-1): a shape matched
to itself scores near 1, a quarter of the pairs of a 4-instance category, and shrinks every
difference), and beside it the paper's n^2 with self-pairs. They match the `simple_mesh` files
without further remeshing, and score on simple_mesh with its groups.txt: the geodesic distance
from the predicted source vertex to the nearest vertex of the target vertex's true group, over
sqrt(source area). Pair lists are matched like `demo2robot match` (remeshed to 2000) and scored
against the true vertex on the input source mesh. Err = 100 x mean; AUC over linspace(0, 0.1, 40).
Category scores average their pairs; "all" and "held_out" average categories.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np
from pydantic import BaseModel

from demo2robot.datasets.densecorr3d import DenseCorr3D, Instance
from demo2robot.evaluation.methods import BenchMethod
from demo2robot.features.config import FeatureConfig
from demo2robot.features.extract import auto_for_appearance
from demo2robot.geometry.mesh import Mesh
from demo2robot.evaluation.metrics import AUC_THRESHOLDS, accuracy_curve, distance_to_groups, geodesic_errors, semantic_errors
from demo2robot.evaluation.pairs import ground_truth_rows, read_pairs
from demo2robot.io.meshes import load_mesh
from demo2robot.matching.matcher import MatchConfig, MatchInput, prepare_input

QUICK_CATEGORIES = ("banana", "mug", "chair", "cucumber")
QUICK_INSTANCES = 4
MAX_GT_ROWS = 1000  # pair-list rows scored per pair (evenly spaced): one heat solve each


class Score(BaseModel):
    auc: float
    err: float


class CategoryScore(Score):
    pairs: int  # without self-pairs
    self_pairs: int = 0
    # the paper's n^2 protocol, self-pairs included (None for pair lists: no self-pairs there)
    with_self: Score | None = None


class MethodReport(BaseModel):
    all: Score  # categories averaged, pairs without self-pairs
    held_out: Score
    categories: dict[str, CategoryScore]
    sec_per_pair: float
    all_with_self: Score | None = None  # the same with self-pairs (n^2), for comparison with the paper
    held_out_with_self: Score | None = None


class BenchReport(BaseModel):
    suite: str
    methods: dict[str, MethodReport]
    warnings: list[str] = []  # e.g. `auto` features on untextured shapes taken as HKS/WKS


@dataclass
class _Tally:
    """Per method: per category the pairs' errors summaries, plus the mean accuracy curve."""

    curves: dict[str, list[np.ndarray]] = field(default_factory=dict)
    errs: dict[str, list[float]] = field(default_factory=dict)
    self_pair: dict[str, list[bool]] = field(default_factory=dict)
    seconds: float = 0.0
    pairs: int = 0

    def add(self, category: str, errors: np.ndarray, seconds: float, self_pair: bool = False) -> None:
        self.curves.setdefault(category, []).append(accuracy_curve(errors))
        self.errs.setdefault(category, []).append(float(errors.mean()) if errors.size else float("nan"))
        self.self_pair.setdefault(category, []).append(self_pair)
        self.seconds += seconds
        self.pairs += 1


@dataclass
class BenchResult:
    report: BenchReport
    curves: dict[str, np.ndarray]  # method -> accuracy at AUC_THRESHOLDS, averaged over categories
    held_out: set[str]


def _score(curves: list[np.ndarray], errs: list[float]) -> Score:
    if not curves:
        return Score(auc=float("nan"), err=float("nan"))
    return Score(auc=float(np.mean(curves, axis=0).mean()), err=100 * float(np.nanmean(errs)))


def _pooled(scores: dict[str, Score], names) -> Score:
    names = [n for n in names if n in scores]
    if not names:
        return Score(auc=float("nan"), err=float("nan"))
    return Score(auc=float(np.mean([scores[n].auc for n in names])), err=float(np.mean([scores[n].err for n in names])))


def _summarise(tally: _Tally, held_out: set[str], extra_seconds: float) -> tuple[MethodReport, np.ndarray]:
    """Per category and pooled: pairs without self-pairs (the headline), and all n^2 beside them when
    there were self-pairs. The curve is the headline's, averaged over categories."""
    cats, cat_curves, with_self = {}, {}, {}
    for cat, curves in tally.curves.items():
        others = [k for k, own in enumerate(tally.self_pair[cat]) if not own]
        head = _score([curves[k] for k in others], [tally.errs[cat][k] for k in others])
        both = _score(curves, tally.errs[cat]) if len(others) < len(curves) else None
        if both is not None:
            with_self[cat] = both
        cats[cat] = CategoryScore(auc=head.auc, err=head.err, pairs=len(others), self_pairs=len(curves) - len(others),
                                  with_self=both)
        if others:
            cat_curves[cat] = np.mean([curves[k] for k in others], axis=0)
    all_curve = np.mean(list(cat_curves.values()), axis=0) if cat_curves else np.full(len(AUC_THRESHOLDS), np.nan)
    report = MethodReport(all=_pooled(cats, list(cats)), held_out=_pooled(cats, sorted(held_out)), categories=cats,
                          sec_per_pair=(tally.seconds + extra_seconds) / max(tally.pairs, 1),
                          all_with_self=_pooled(with_self, list(with_self)) if with_self else None,
                          held_out_with_self=_pooled(with_self, sorted(held_out)) if with_self else None)
    return report, all_curve


MeshRef = tuple[str, Callable[[], tuple[Mesh, Mesh | None]]]  # key, loader -> (geometry, appearance or None)


def _run(suite: str, jobs, methods: dict[str, BenchMethod], held_out: set[str], prepared: "_Prepared",
         report: Callable[[str], None] | None) -> BenchResult:
    """jobs: iterable of (category, label, source MeshRef, target MeshRef, scorer(t2s) -> errors)."""
    tallies = {name: _Tally() for name in methods}
    for category, label, a, b, scorer in jobs:
        own = a[0] == b[0]  # a shape matched to itself
        for name, method in methods.items():
            if report:
                report(f"{category}: {label} [{name}]")
            src, tgt = prepared.get(method.features, *a), prepared.get(method.features, *b)
            t0 = time.perf_counter()
            t2s = method.run(src, tgt)
            tallies[name].add(category, scorer(t2s), time.perf_counter() - t0, own)
    reports, curves = {}, {}
    for name, tally in tallies.items():
        # per-mesh preparation (remesh, operators, features) is shared by the pairs; pyFM builds its own bases inside its time
        extra = 0.0 if name == "pyfm" else prepared.seconds.get(prepared.key(methods[name].features), 0.0)
        reports[name], curves[name] = _summarise(tally, held_out, extra)
    return BenchResult(BenchReport(suite=suite, methods=reports, warnings=prepared.warnings), curves, held_out)


class _Prepared:
    """MatchInputs made once per (features, mesh) and reused across pairs and methods; timed per features."""

    def __init__(self, config: MatchConfig, meshes=()):
        """`meshes`: every mesh the run renders; `auto` features become HKS/WKS for the whole run
        when one of them has no texture or vertex colours (both sides of a pair need the same)."""
        features, warning = auto_for_appearance(config.features, meshes)
        self.config = config.model_copy(update={"features": features})
        self.warnings = [warning] if warning else []
        self.cache: dict[tuple[str, str], MatchInput] = {}
        self.seconds: dict[str, float] = {}

    def key(self, features: FeatureConfig | None) -> str:
        # the run's `auto` taken as HKS/WKS: the rows on the run's own features get the fit `match` uses
        # for such pairs (methods.demo2robot_method); a row naming HKS/WKS itself keeps the paper's
        own = "#auto-untextured" if features is None and self.warnings else ""
        return (features or self.config.features).model_dump_json() + own

    def get(self, features: FeatureConfig | None, mesh_key: str, load) -> MatchInput:
        untextured = features is None and bool(self.warnings)
        fkey = self.key(features)
        if (fkey, mesh_key) not in self.cache:
            t0 = time.perf_counter()
            config = self.config if features is None else self.config.model_copy(update={"features": features})
            geometry, appearance = load()
            item = prepare_input(geometry, config, appearance=appearance)
            if untextured:
                item = replace(item, used=item.used.model_copy(update={"auto_untextured": True}))
            self.cache[fkey, mesh_key] = item
            self.seconds[fkey] = self.seconds.get(fkey, 0.0) + time.perf_counter() - t0
        return self.cache[fkey, mesh_key]


def run_dataset(suite: str, dataset: DenseCorr3D, methods: dict[str, BenchMethod], config: MatchConfig,
                categories: list[str] | None = None, max_instances: int | None = None,
                report: Callable[[str], None] | None = None, split: str = "test") -> BenchResult:
    """`split`: "test" for scores, "val" for choosing settings (the training set's validation instances)."""
    by_cat = dataset.categories(split)
    if categories:
        missing = [c for c in categories if c not in by_cat]
        if missing:
            raise ValueError(f"no {split} instances for: {', '.join(missing)}")
        by_cat = {c: by_cat[c] for c in categories}
    if max_instances:
        by_cat = {c: v[:max_instances] for c, v in by_cat.items()}
    held_out = dataset.held_out() & set(by_cat)
    group_dist: dict[str, np.ndarray] = {}

    colour: dict[str, Mesh | None] = {}  # each color_mesh parsed once, whatever the feature configs

    def appearance(inst: Instance) -> Mesh | None:
        if inst.id not in colour:
            colour[inst.id] = load_mesh(inst.color_mesh_path) if inst.color_mesh_path.exists() else None
        return colour[inst.id]

    def shown(inst: Instance) -> Mesh:  # what gets rendered: color_mesh, else simple_mesh (matcher.prepare_input)
        mesh = appearance(inst)
        return inst.simple_mesh if mesh is None else mesh
    instances = [i for cat in by_cat.values() for i in cat]
    prepared = _Prepared(config.model_copy(update={"vertices": None}),  # simple_mesh is already the remesh
                         [shown(i) for i in instances] if config.features.kind == "auto" else [])

    def ref(inst: Instance) -> MeshRef:
        return inst.id, lambda: (inst.simple_mesh, appearance(inst))

    def jobs():
        for cat, instances in by_cat.items():
            for a in instances:
                for b in instances:
                    if a.id not in group_dist:
                        group_dist[a.id] = distance_to_groups(a.simple_mesh.vertices, a.simple_mesh.faces, a.groups)
                    yield cat, f"{a.name} -> {b.name}", ref(a), ref(b), semantic_scorer(a, b, group_dist[a.id])

    return _run(suite, jobs(), methods, held_out, prepared, report)


def semantic_scorer(a: Instance, b: Instance, dist: np.ndarray):
    if len(a.groups) != len(b.groups):
        raise ValueError(f"{a.id} has {len(a.groups)} groups but {b.id} has {len(b.groups)}")
    return lambda t2s: semantic_errors(a.simple_mesh.vertices, a.simple_mesh.faces, a.groups, b.labels, t2s, dist)


def run_pairs(pairs_file: str | Path, methods: dict[str, BenchMethod], config: MatchConfig,
              report: Callable[[str], None] | None = None) -> BenchResult:
    specs = read_pairs(pairs_file)
    meshes: dict[Path, Mesh] = {}

    def mesh(path: Path) -> Mesh:
        if path not in meshes:
            meshes[path] = load_mesh(path)
        return meshes[path]
    shown = [mesh(p) for spec in specs for p in (spec.source, spec.target)] if config.features.kind == "auto" else []
    prepared = _Prepared(config, shown)

    def jobs():
        for spec in specs:
            source, target = mesh(spec.source), mesh(spec.target)
            src_rows, tgt_rows = ground_truth_rows(spec, source.n_vertices, target.n_vertices)
            if len(src_rows) > MAX_GT_ROWS:
                keep = np.linspace(0, len(src_rows) - 1, MAX_GT_ROWS).astype(int)
                src_rows, tgt_rows = src_rows[keep], tgt_rows[keep]

            def scorer(t2s, source=source, src_rows=src_rows, tgt_rows=tgt_rows):
                return geodesic_errors(source.vertices, source.faces, t2s[tgt_rows], src_rows)

            a = (str(spec.source), lambda m=source: (m, None))
            b = (str(spec.target), lambda m=target: (m, None))
            yield spec.name, f"{spec.source.name} -> {spec.target.name}", a, b, scorer

    return _run("pairs", jobs(), methods, set(), prepared, report)
