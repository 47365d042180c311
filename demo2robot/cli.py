"""The `demo2robot` command line: one small function per command, each calling one stage."""

from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Optional

import typer
from rich.console import Console
from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

from demo2robot.errors import InputError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="demo2robot: dense 3D semantic correspondence (DenseMatcher) from a human demo to a robot.",
)
err = Console(stderr=True)


def main() -> None:
    try:
        app()
    except InputError as exc:  # bad input: one line, exit 2, no traceback
        err.print(f"demo2robot: error: {exc}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)
    except KeyboardInterrupt:
        err.print("demo2robot: interrupted", markup=False)
        sys.exit(130)


@contextmanager
def stage_progress(enabled: bool, total: int) -> Iterator:
    """Yields report(stage_name); draws a rich progress line on stderr when enabled."""
    if not enabled:
        yield lambda stage: None
        return
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(), console=err, transient=True) as bar:
        task = bar.add_task("starting", total=total)
        seen: list[str] = []

        def report(stage: str) -> None:
            if seen:
                bar.advance(task)
            seen.append(stage)
            bar.update(task, description=f"[{len(seen)}/{total}] {stage}")

        yield report


def _load(path: Path):
    from demo2robot.io.meshes import load_mesh

    return load_mesh(path)


def _check_output(path: Path, suffix: str) -> None:
    if path.suffix.lower() != suffix:
        raise InputError(path, f"output file must end in {suffix}")
    if path.exists() and path.is_dir():
        raise InputError(path, "is a directory; give a file name")


@app.command()
def match(
    source: Path = typer.Argument(..., help="source (template) mesh: OBJ, PLY, OFF, STL, GLB"),
    target: Path = typer.Argument(..., help="target mesh"),
    out: Path = typer.Option(..., "--out", "-o", help="map file to write (.npz)"),
    features: str = typer.Option("geometric", help="hks | wks | geometric (HKS + WKS)"),
    vertices: int = typer.Option(2000, help="remeshing target vertex count (the paper's 2000); 0 = no remeshing"),
    p2p: str = typer.Option("nn", help="point map from the functional map: nn | argmax | hungarian"),
    zoomout: int = typer.Option(0, help="refine with ZoomOut up to this many eigenfunctions (0 = off)"),
    picture: Optional[Path] = typer.Option(None, help="also write a correspondence picture (.png)"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object (timings, counts) on stdout, nothing else"),
) -> None:
    """Dense correspondence SOURCE -> TARGET, written as MAP.npz on the input meshes' vertices."""
    from demo2robot.matching.correspondence import Correspondence
    from demo2robot.matching.features import FEATURE_KINDS
    from demo2robot.matching.matcher import MatchConfig, match_meshes

    if features not in FEATURE_KINDS:
        raise InputError(None, f"--features must be one of {', '.join(FEATURE_KINDS)} (got '{features}')")
    if p2p not in ("nn", "argmax", "hungarian"):
        raise InputError(None, f"--p2p must be nn, argmax or hungarian (got '{p2p}')")
    if vertices and vertices < 50:
        raise InputError(None, f"--vertices must be 0 or at least 50 (got {vertices})")
    _check_output(out, ".npz")
    if picture is not None:
        _check_output(picture, ".png")
    config = MatchConfig(vertices=vertices or None, features=features, p2p=p2p, zoomout=zoomout or None)

    t0 = time.perf_counter()
    src_mesh, tgt_mesh = _load(source), _load(target)
    load_time = time.perf_counter() - t0
    if not as_json:
        kinds = {"hks": "HKS", "wks": "WKS", "geometric": "HKS + WKS"}[features]
        err.print(f"features: {features} ({kinds} spectral descriptors, {config.descriptors_per_type} per type)")
    with stage_progress(not as_json, 5) as report:
        result = match_meshes(src_mesh, tgt_mesh, config, report)
    Correspondence(result.target_to_source, result.source_to_target, result.C, features).save(out)
    if picture is not None:
        from demo2robot.viz.correspondence import render_correspondence

        render_correspondence(src_mesh, tgt_mesh, result.target_to_source, picture)
    timings = {"load": load_time, **result.timings}
    timings["total"] = load_time + result.timings["total"]
    summary = {
        "output": str(out),
        "features": features,
        "timings": {k: round(v, 4) for k, v in timings.items()},
        "vertices": {
            "source_input": src_mesh.n_vertices,
            "target_input": tgt_mesh.n_vertices,
            "source_remeshed": result.source.mesh.n_vertices,
            "target_remeshed": result.target.mesh.n_vertices,
        },
        "fmap": {"k": int(result.C.shape[0]), "iterations": result.fmap.iterations, "converged": result.fmap.converged},
    }
    if picture is not None:
        summary["picture"] = str(picture)
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        err.print(f"map written to {out} ({summary['vertices']['target_input']} target vertices) "
                  f"in {timings['total']:.1f} s")
        if picture is not None:
            err.print(f"picture written to {picture}")


@app.command()
def quickstart(
    out: Path = typer.Option(Path("outputs/quickstart"), "--out", "-o", help="folder for the shapes, map and picture"),
    seed: int = typer.Option(1, help="seed of the pair of sample shapes"),
    vertices: int = typer.Option(2000, help="remeshing target vertex count"),
) -> None:
    """Generate two different deformed sample shapes, match them, and write the map and a picture."""
    from demo2robot.datasets.samples import blob_creature, correspondence_by_direction
    from demo2robot.evaluation.metrics import auc, geodesic_errors
    from demo2robot.io.meshes import save_mesh
    from demo2robot.matching.correspondence import Correspondence
    from demo2robot.matching.matcher import MatchConfig, match_meshes
    from demo2robot.viz.correspondence import render_correspondence

    import numpy as np

    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    source = blob_creature(seed, subdivisions=5)
    target = blob_creature(seed + 1, subdivisions=4)
    src_path = save_mesh(source.mesh, out / "source.ply")
    tgt_path = save_mesh(target.mesh, out / "target.ply")
    err.print(f"sample shapes: {src_path} ({source.mesh.n_vertices} vertices), {tgt_path} ({target.mesh.n_vertices} vertices)")
    err.print("features: geometric (HKS + WKS spectral descriptors)")
    with stage_progress(True, 5) as report:
        result = match_meshes(source.mesh, target.mesh, MatchConfig(vertices=vertices), report)
    map_path = Correspondence(result.target_to_source, result.source_to_target, result.C, "geometric").save(out / "map.npz")
    truth = correspondence_by_direction(source, target)
    sample = np.random.default_rng(0).choice(len(truth), size=min(500, len(truth)), replace=False)
    errors = geodesic_errors(source.mesh.vertices, source.mesh.faces, result.target_to_source[sample], truth[sample])
    title = f"geometric features: mean geodesic error {errors.mean():.3f}, AUC {auc(errors):.3f}"
    pic_path = render_correspondence(source.mesh, target.mesh, result.target_to_source, out / "correspondence.png", title)
    typer.echo(f"map:     {map_path}")
    typer.echo(f"picture: {pic_path}")
    typer.echo(f"meshes:  {src_path}, {tgt_path}")
    typer.echo(f"quality against the generator's ground truth ({len(sample)} target vertices): "
               f"mean normalised geodesic error {errors.mean():.4f}, AUC@0.1 {auc(errors):.3f}")
    typer.echo(f"time: {result.timings['total']:.1f} s ({', '.join(f'{k} {v:.2f}' for k, v in result.timings.items() if k != 'total')})")


if __name__ == "__main__":
    main()
