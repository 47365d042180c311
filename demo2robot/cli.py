"""The `demo2robot` command line: one small function per command, each calling one stage."""

from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Iterator, Optional

import numpy as np
import typer
from rich.console import Console
from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

from demo2robot.cli_help import ReadableTyper
from demo2robot.errors import InputError
from demo2robot.matching.geometric_check import LEARNED_SLACK

app = ReadableTyper(  # help that names values by metavar, not Python type (cli_help.py)
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="demo2robot: dense 3D semantic correspondence (DenseMatcher) from a human demo to a robot.",
)
dataset_app = ReadableTyper(no_args_is_help=True, help="Generate datasets in the DenseCorr3D layout.")
app.add_typer(dataset_app, name="dataset")
err = Console(stderr=True, soft_wrap=True)  # one message, one line (no wrapping at 80 columns)


def setup_logging() -> None:
    """The pipeline's log lines (which backbone, which checkpoint, fallbacks) on stderr."""
    import logging

    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("demo2robot: %(levelname)s: %(message)s"))
    log = logging.getLogger("demo2robot")
    log.handlers[:] = [handler]
    log.setLevel(logging.INFO)
    log.propagate = False


def main() -> None:
    setup_logging()
    try:
        app()
    except InputError as exc:  # bad input: one line, exit 2, no traceback
        err.print(f"demo2robot: error: {exc}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)
    except KeyboardInterrupt:
        err.print("demo2robot: interrupted", markup=False)
        sys.exit(130)
    except SystemExit as exc:
        if exc.code == 130:  # typer turns Ctrl-C into a silent exit 130: say why it stopped
            err.print("demo2robot: interrupted", markup=False)
        raise
    except ModuleNotFoundError as exc:
        if exc.name != "open3d":
            raise
        # open3d comes from an extra (two wheels of one package): say which to install
        err.print("demo2robot: error: open3d is not installed: pip install 'demo2robot[open3d-cpu]' "
                  "(or [open3d-full]); `make setup` picks one", markup=False)
        sys.exit(2)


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


def feature_config(features: str, weights: Optional[Path], checkpoint: Optional[Path], no_refiner: bool,
                   upsample: str, views: int, resolution: int, dinov2_size: str, geometric_weight: float = 0.0):
    from demo2robot.features.config import FEATURE_KINDS, FeatureConfig, RenderConfig

    if features not in FEATURE_KINDS:
        raise InputError(None, f"--features must be one of {', '.join(FEATURE_KINDS)} (got '{features}')")
    if upsample not in ("bilinear", "jbu"):
        raise InputError(None, f"--upsample must be bilinear or jbu (got '{upsample}')")
    if dinov2_size not in ("small", "base", "large"):
        raise InputError(None, f"--dinov2-size must be small, base or large (got '{dinov2_size}')")
    if views < 1 or resolution < 32:
        raise InputError(None, "--views must be at least 1 and --resolution at least 32")
    if not 0 <= geometric_weight < 1:
        raise InputError(None, f"--geometric-weight must be at least 0 and below 1 (got {geometric_weight})")
    return FeatureConfig(kind=features, dinov2_size=dinov2_size, weights=str(weights) if weights else None,
                         checkpoint=str(checkpoint) if checkpoint else None, refine=not no_refiner,
                         render=RenderConfig(views=views, resolution=resolution, upsample=upsample),
                         geometric_weight=geometric_weight)


FEATURES_HELP = ("auto (dinov2 when its weights are local, else colour) | colour (offline default) | randconv | "
                 "dinov2 | geometric (HKS + WKS) | hks | wks")
# the feature options of the commands that match two meshes (match, color-transfer; bench the ones it
# has), defined once so that they cannot drift: tests/test_cli.py compares them, defaults included
FeaturesOpt = Annotated[str, typer.Option("--features", metavar="KIND", help=FEATURES_HELP)]
WeightsOpt = Annotated[Optional[Path], typer.Option(
    "--weights", metavar="DIR", help="DINOv2 weights folder (else $DEMO2ROBOT_DINOV2, else the HF cache)")]
Dinov2SizeOpt = Annotated[str, typer.Option("--dinov2-size", metavar="small|base|large", help="DINOv2 model size")]
CheckpointOpt = Annotated[Optional[Path], typer.Option(
    "--checkpoint", metavar="FILE", help="refiner checkpoint (default: the one shipped for the backbone)")]
NoRefinerOpt = Annotated[bool, typer.Option("--no-refiner", help="lifted 2D features straight into the functional map")]
UpsampleOpt = Annotated[str, typer.Option("--upsample", metavar="bilinear|jbu",
                                          help="feature upsampling: bilinear, or jbu (joint bilateral, RGB-guided)")]
ViewsOpt = Annotated[int, typer.Option("--views", metavar="N", help="rendered views (3 lateral + top + bottom)")]
ResolutionOpt = Annotated[int, typer.Option("--resolution", metavar="PX", help="render size in pixels (384; 512 optional)")]
GeometricCheckOpt = Annotated[bool, typer.Option(
    "--geometric-check/--no-geometric-check", help="learned features: also fit HKS/WKS and keep that map where it fits "
                                                   f"HKS/WKS better and the learned features less than {LEARNED_SLACK:g}x worse "
                                                   "(catches whole-shape flips; see the README)")]
GeometricWeightOpt = Annotated[float, typer.Option(
    "--geometric-weight", metavar="W", help="learned features: share of the descriptor term given to HKS/WKS beside them "
                                          "(0: learned only)")]


@app.command()
def match(
    source: Path = typer.Argument(..., metavar="SOURCE", help="source (template) mesh: OBJ, PLY, OFF, STL, GLB"),
    target: Path = typer.Argument(..., metavar="TARGET", help="target mesh"),
    out: Path = typer.Option(..., "--out", "-o", metavar="MAP.npz", help="map file to write (.npz)"),
    features: FeaturesOpt = "auto",
    weights: WeightsOpt = None,
    dinov2_size: Dinov2SizeOpt = "base",
    checkpoint: CheckpointOpt = None,
    no_refiner: NoRefinerOpt = False,
    upsample: UpsampleOpt = "bilinear",
    views: ViewsOpt = 5,
    resolution: ResolutionOpt = 384,
    geometric_weight: GeometricWeightOpt = 0.0,
    keypoints: Optional[Path] = typer.Option(None, metavar="KP.json", help="JSON of source keypoints to transfer (points or vertex ids)"),
    vertices: int = typer.Option(2000, metavar="N", help="remeshing target vertex count (the paper's 2000); 0 = no remeshing"),
    remesh: str = typer.Option("paper", metavar="paper|fast", help="remeshing search: the paper's, or fast (unchecked, "
                               "for big fused scans; see the README)"),
    p2p: str = typer.Option("nn", metavar="nn|argmax|hungarian", help="point map from the functional map"),
    zoomout: int = typer.Option(50, metavar="K", help="refine the functional map with ZoomOut up to this many eigenfunctions (0 = off)"),
    orientation: Optional[float] = typer.Option(None, metavar="W", help="weight of the orientation-preserving term (tells left from "
                                                "right; assumes the same handedness; 0 = off) \\[default: 0; 1e-4 where auto "
                                                "features meet an untextured mesh]"),
    partial: str = typer.Option("off", metavar="off|auto|on", help="partial functional maps for one-sided scans: auto "
                                "when a mesh's open area says so (see the README)"),
    geometric_check: GeometricCheckOpt = True,
    picture: Optional[Path] = typer.Option(None, metavar="PNG", help="also write a correspondence picture (.png)"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object (timings, counts) on stdout, nothing else"),
) -> None:
    """Dense correspondence SOURCE -> TARGET, written as MAP.npz on the input meshes' vertices."""
    from demo2robot.matching.fmap import FmapConfig
    from demo2robot.matching.correspondence import Correspondence
    from demo2robot.matching.matcher import MatchConfig, match_meshes
    from demo2robot.matching.partial import PartialConfig
    from demo2robot.matching.transfer import load_keypoints, transfer_keypoints

    if p2p not in ("nn", "argmax", "hungarian"):
        raise InputError(None, f"--p2p must be nn, argmax or hungarian (got '{p2p}')")
    if remesh not in ("paper", "fast"):
        raise InputError(None, f"--remesh must be paper or fast (got '{remesh}')")
    if vertices and vertices < 50:
        raise InputError(None, f"--vertices must be 0 or at least 50 (got {vertices})")
    if orientation is not None and orientation < 0:
        raise InputError(None, f"--orientation must be at least 0 (got {orientation})")
    if partial not in ("off", "auto", "on"):
        raise InputError(None, f"--partial must be off, auto or on (got '{partial}')")
    _check_output(out, ".npz")
    if picture is not None:
        _check_output(picture, ".png")
    fc = feature_config(features, weights, checkpoint, no_refiner, upsample, views, resolution, dinov2_size,
                        geometric_weight)
    config = MatchConfig(vertices=vertices or None, features=fc, p2p=p2p, zoomout=zoomout or None,
                         fast_remesh=remesh == "fast", fmap=FmapConfig(orientation=orientation or 0.0),
                         partial=PartialConfig(mode=partial), geometric_check=geometric_check)

    t0 = time.perf_counter()
    src_mesh, tgt_mesh = _load(source), _load(target)
    source_kp = load_keypoints(keypoints, src_mesh) if keypoints else None
    load_time = time.perf_counter() - t0
    with stage_progress(not as_json, 11 if geometric_check else 8) as report:  # the check: 3 stages more
        result = match_meshes(src_mesh, tgt_mesh, config, report, keep_fit=orientation is not None)
    Correspondence(result.target_to_source, result.source_to_target, result.C, result.features.model_dump_json()).save(out)
    if picture is not None:
        from demo2robot.viz.correspondence import render_correspondence

        render_correspondence(src_mesh, tgt_mesh, result.target_to_source, picture)
    summary = {
        "output": str(out),
        **_match_summary(result, src_mesh, tgt_mesh, load_time),
        "fmap": {"k": int(result.C.shape[0]), "iterations": result.fmap.iterations, "converged": result.fmap.converged,
                 "k_fit": result.fit.k, "orientation": result.fit.orientation,
                 "eigenvalues": result.fit.eigenvalues, "terms": {k: round(v, 8) for k, v in result.fmap.terms.items()}},
        "overlap": result.overlap.summary(),
    }
    if source_kp is not None:
        summary["keypoints"] = [k.model_dump() for k in transfer_keypoints(source_kp, result.source_to_target, src_mesh, tgt_mesh)]
    if picture is not None:
        summary["picture"] = str(picture)
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        err.print(f"map written to {out} ({summary['vertices']['target_input']} target vertices) "
                  f"in {summary['timings']['total']:.1f} s")
        for side, n in summary["faces_rewound"].items():
            if n:
                err.print(f"{side}: {n} faces of the remesh were wound against the rest or inward: reversed")
        if result.check is not None:
            err.print("geometric check: kept the " + ("HKS/WKS map (it fits HKS/WKS better than the learned map, and "
                                                      f"the learned features less than {LEARNED_SLACK:g}x worse)"
                                                      if result.check.kept == "hks-wks" else "learned map"))
        for kp in summary.get("keypoints", []):
            err.print(f"keypoint {kp['name']}: source vertex {kp['source_vertex']} -> target vertex {kp['target_vertex']} "
                      f"at {', '.join(f'{x:.4f}' for x in kp['target_point'])}")
        if picture is not None:
            err.print(f"picture written to {picture}")


def _match_summary(result, src_mesh, tgt_mesh, load_time: float, **extra_times: float) -> dict:
    """What match and color-transfer --json say of a matching: the features used, timings, counts."""
    timings = {"load": load_time, **{k: v for k, v in result.timings.items() if k != "total"}, **extra_times}
    timings["total"] = load_time + result.timings["total"] + sum(extra_times.values())
    return {
        "features": result.features.model_dump(),
        "geometric_check": result.check.as_dict() if result.check is not None else None,
        "timings": {k: round(v, 4) for k, v in timings.items()},
        "vertices": {
            "source_input": src_mesh.n_vertices,
            "target_input": tgt_mesh.n_vertices,
            "source_remeshed": result.source.mesh.n_vertices,
            "target_remeshed": result.target.mesh.n_vertices,
        },
        # faces of each remesh wound against the rest or inward, reversed (geometry/orientation.py)
        "faces_rewound": {"source": result.source.faces_rewound, "target": result.target.faces_rewound},
    }


@app.command("color-transfer")
def color_transfer(
    source: Path = typer.Argument(..., metavar="SOURCE", help="coloured source mesh"),
    target: Path = typer.Argument(..., metavar="TARGET", help="target mesh (its colours, if any, are replaced)"),
    out: Path = typer.Option(..., "--out", "-o", metavar="PLY", help="coloured simplified target (.ply)"),
    png: Optional[Path] = typer.Option(None, "--png", metavar="PNG", help="also write source | coloured target side by side (.png)"),
    features: FeaturesOpt = "auto",
    weights: WeightsOpt = None,
    dinov2_size: Dinov2SizeOpt = "base",
    checkpoint: CheckpointOpt = None,
    no_refiner: NoRefinerOpt = False,
    upsample: UpsampleOpt = "bilinear",
    views: ViewsOpt = 5,
    resolution: ResolutionOpt = 384,
    geometric_weight: GeometricWeightOpt = 0.0,
    geometric_check: GeometricCheckOpt = True,
    vertices: int = typer.Option(2000, metavar="N", help="remeshing target vertex count"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object (outputs, features used, timings, "
                                                      "counts) on stdout, nothing else"),
) -> None:
    """Colour the simplified TARGET from SOURCE through the dense map (the paper's section 6.3)."""
    from dataclasses import replace as dc_replace

    from demo2robot.io.meshes import save_mesh
    from demo2robot.matching.matcher import MatchConfig, match_meshes
    from demo2robot.matching.transfer import transfer_colors

    _check_output(out, ".ply")
    if png is not None:
        _check_output(png, ".png")
    if vertices < 50:
        raise InputError(None, f"--vertices must be at least 50 (got {vertices})")
    fc = feature_config(features, weights, checkpoint, no_refiner, upsample, views, resolution, dinov2_size,
                        geometric_weight)
    t0 = time.perf_counter()
    src_mesh, tgt_mesh = _load(source), _load(target)
    if not src_mesh.has_appearance:
        raise InputError(source, "has no texture or vertex colours to transfer")
    load_time = time.perf_counter() - t0
    with stage_progress(not as_json, 11 if geometric_check else 8) as report:
        result = match_meshes(src_mesh, tgt_mesh, MatchConfig(vertices=vertices, features=fc,
                                                              geometric_check=geometric_check), report)
    t1 = time.perf_counter()
    simplified = result.target.mesh
    simplified = dc_replace(simplified, vertices=result.target.transform.invert(simplified.vertices))  # back to input units
    colored = transfer_colors(result.source.mesh.vertex_colors, simplified, result.remeshed_target_to_source)
    save_mesh(colored, out)
    if png is not None:
        from demo2robot.viz.transfer import render_color_transfer

        render_color_transfer(result.source.mesh, colored, png)
    summary = {"output": str(out), "picture": str(png) if png else None,
               **_match_summary(result, src_mesh, tgt_mesh, load_time, transfer=time.perf_counter() - t1)}
    summary["vertices"]["output"] = colored.n_vertices
    if as_json:
        typer.echo(json.dumps(summary))
        return
    typer.echo(f"coloured target: {out} ({colored.n_vertices} vertices, features {result.features.backbone or result.features.kind})")
    if png is not None:
        typer.echo(f"picture: {png}")


@app.command()
def train(
    data: str = typer.Option("synthetic", metavar="synthetic|DIR", help="'synthetic' (generated training set) or a DenseCorr3D folder"),
    out: Path = typer.Option(..., "--out", "-o", metavar="CKPT.pt", help="checkpoint to write (.pt)"),
    backbone: str = typer.Option("colour", metavar="NAME", help="2D backbone whose lifted features are refined"),
    epochs: int = typer.Option(8, metavar="N", help="passes over the augmented training pool"),
    variants: int = typer.Option(2, metavar="N", help="augmented samples per training instance"),
    width: int = typer.Option(256, metavar="N", help="DiffusionNet width (the paper: 512)"),
    blocks: int = typer.Option(4, metavar="N", help="DiffusionNet blocks"),
    out_dim: int = typer.Option(512, metavar="N", help="output feature channels"),
    preservation: float = typer.Option(0.1, metavar="W", help="preservation-loss weight (0: the ablation)"),
    posenc: int = typer.Option(0, metavar="N", help="octaves of the xyz positional encoding in the input (the paper: 6)"),
    batch: int = typer.Option(8, metavar="N", help="meshes per step, all processes together (the paper: 8)"),
    lr: float = typer.Option(1e-3, metavar="LR", help="Adam learning rate"),
    pairs: int = typer.Option(4096, metavar="N", help="vertex pairs per mesh pair and kind"),
    vertices: str = typer.Option("500,2500", metavar="MIN,MAX", help="range of the remeshing target (the paper: 500,2500)"),
    instances: int = typer.Option(14, metavar="N", help="synthetic training instances per category (4 of them validate)"),
    categories: Optional[str] = typer.Option(None, metavar="A,B", help="comma-separated synthetic categories (default: every non-held-out one)"),
    weights: Optional[Path] = typer.Option(None, metavar="DIR", help="DINOv2 weights folder, for --backbone dinov2-*"),
    resolution: int = typer.Option(384, metavar="PX", help="render size in pixels"),
    device: str = typer.Option("auto", metavar="auto|cpu|cuda", help="where the refiner trains (auto: this process's GPU if any)"),
    seed: int = typer.Option(0, metavar="N", help="seed of the augmentation, batches and initial weights"),
) -> None:
    """Train the DiffusionNet refiner with the semantic-distance and preservation losses.

    On several GPUs (or CPU processes): torchrun --nproc-per-node N -m demo2robot.training [options]."""
    from demo2robot.training import distributed
    from demo2robot.training.train import TrainConfig, save
    from demo2robot.training.train import train as run_training

    _check_output(out, ".pt")
    try:
        vmin, vmax = _int_pair(vertices, "--vertices")
        config = TrainConfig(backbone=backbone, epochs=epochs, variants=variants, width=width, blocks=blocks,
                             out_dim=out_dim, preservation=preservation, seed=seed, posenc_frequencies=posenc,
                             batch=batch, lr=lr, pairs=pairs, vertices_min=vmin, vertices_max=vmax,
                             weights=str(weights) if weights else None, render={"resolution": resolution})
        ranks = distributed.start(device)
    except ValueError as exc:
        raise InputError(None, str(exc).splitlines()[-1].strip()) from None
    try:
        result, dataset = _train_on_ranks(data, instances, categories, config, ranks, run_training)
    finally:
        distributed.stop(ranks)
    if not ranks.main:
        return
    save(result, out, dataset, config)
    best = result.epochs[result.best_epoch - 1]
    typer.echo(f"checkpoint: {out} (epoch {best.epoch} of {len(result.epochs)}, validation AUC {best.val_auc:.4f}, "
               f"backbone {config.backbone}, {ranks.world} process{'es' if ranks.world > 1 else ''} on {ranks.device.type})")


def _int_pair(text: str, option: str) -> tuple[int, int]:
    parts = text.split(",")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise ValueError(f"{option} must be two whole numbers MIN,MAX (got '{text}')")
    return int(parts[0]), int(parts[1])


def _train_on_ranks(data, instances, categories, config, ranks, run_training):
    """The data (rank 0 generates a synthetic set first, so ranks never write one cache folder
    together), then the training; only rank 0 shows progress."""
    from rich.progress import BarColumn, MofNCompleteColumn

    from demo2robot.datasets.densecorr3d import DenseCorr3D
    from demo2robot.training.data import synthetic_training_set

    def load(report=lambda s: None):
        try:
            return synthetic_training_set(instances, categories=_csv(categories), progress=report) \
                if data == "synthetic" else DenseCorr3D(data)
        except ValueError as exc:
            raise InputError(None, str(exc)) from None

    if ranks.main:
        with counter_progress("preparing data") as report:
            dataset = load(lambda s: report(f"generating {s}"))
    ranks.barrier()  # the others wait for rank 0's data
    if not ranks.main:
        dataset = load()
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=err, transient=True, disable=not ranks.main) as bar:
        task = bar.add_task("starting", total=None)

        def report(what: str, done: int, total: int) -> None:
            bar.update(task, description=what, completed=done, total=total)

        def epoch_done(log) -> None:
            if ranks.main:
                bar.console.print(f"epoch {log.epoch}: semantic {log.semantic:.4f}, preservation {log.preservation:.4f}, "
                                  f"validation AUC {log.val_auc:.4f}, diffusing channels per block {log.diffusing} ({log.seconds:.0f} s)")

        try:
            return run_training(dataset, config, report if ranks.main else None, epoch_done, ranks), dataset
        except ValueError as exc:
            raise InputError(dataset.root, str(exc)) from None


@app.command()
def quickstart(
    out: Path = typer.Option(Path("outputs/quickstart"), "--out", "-o", metavar="DIR", help="folder for the shapes, map and picture"),
    seed: int = typer.Option(1, metavar="N", help="seed of the pair of sample shapes"),
    vertices: int = typer.Option(2000, metavar="N", help="remeshing target vertex count"),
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
    with stage_progress(True, 8) as report:
        result = match_meshes(source.mesh, target.mesh, MatchConfig(vertices=vertices), report)
    used = result.features
    label = f"{used.backbone} features, refiner {used.refiner or 'none'}" if used.backbone else f"{used.kind} features"
    map_path = Correspondence(result.target_to_source, result.source_to_target, result.C, used.model_dump_json()).save(out / "map.npz")
    truth = correspondence_by_direction(source, target)
    sample = np.random.default_rng(0).choice(len(truth), size=min(500, len(truth)), replace=False)
    errors = geodesic_errors(source.mesh.vertices, source.mesh.faces, result.target_to_source[sample], truth[sample])
    title = f"{label}: mean geodesic error {errors.mean():.3f}, AUC {auc(errors):.3f}"
    pic_path = render_correspondence(source.mesh, target.mesh, result.target_to_source, out / "correspondence.png", title)
    typer.echo(f"map:     {map_path}")
    typer.echo(f"picture: {pic_path}")
    typer.echo(f"meshes:  {src_path}, {tgt_path}")
    typer.echo(f"features: {label}")
    typer.echo(f"quality against the generator's ground truth ({len(sample)} target vertices): "
               f"mean normalised geodesic error {errors.mean():.4f}, AUC@0.1 {auc(errors):.3f}")
    typer.echo(f"time: {result.timings['total']:.1f} s ({', '.join(f'{k} {v:.2f}' for k, v in result.timings.items() if k != 'total')})")


def _csv(value: Optional[str]) -> list[str] | None:
    return [v.strip() for v in value.split(",") if v.strip()] if value else None


@contextmanager
def counter_progress(description: str) -> Iterator:
    """A spinner with a running label, for loops whose length is not worth computing up front. Off a
    terminal (a log file, CI) a spinner shows nothing: there, after 10 s (a quick error stays one
    line), a `demo2robot: progress:` line per new stage, at most every 5 s."""
    if not err.is_terminal:
        start = time.perf_counter()
        last = {"stage": None, "t": 0.0}

        def line(label: str) -> None:
            now = time.perf_counter()
            stage = label.split(" ")[0]
            if now - start >= 10.0 and (stage != last["stage"] or now - last["t"] >= 5.0) and now - last["t"] >= 1.0:
                err.print(f"demo2robot: progress: {description}: {label} ({now - start:.0f} s)", markup=False,
                          highlight=False)
                last.update(stage=stage, t=now)
        yield line
        return
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(), console=err, transient=True) as bar:
        task = bar.add_task(description, total=None)
        yield lambda label: bar.update(task, description=f"{description}: {label}")


@dataset_app.command("synth")
def dataset_synth(
    out: Path = typer.Option(..., "--out", "-o", metavar="DIR", help="dataset root to write"),
    categories: Optional[str] = typer.Option(None, metavar="A,B", help="comma-separated categories (default: the benchmark's 13; task objects by name)"),
    instances: int = typer.Option(8, metavar="N", help="instances per category (held-out categories: --held-out-instances)"),
    held_out_instances: int = typer.Option(6, metavar="N", help="instances per held-out category (all test)"),
    seed: int = typer.Option(0, metavar="N", help="dataset seed"),
) -> None:
    """Synthetic textured categories with semantic groups, in the DenseCorr3D layout."""
    from demo2robot.datasets.synthetic.categories import CATEGORIES
    from demo2robot.datasets.synthetic.generate import generate_dataset
    from demo2robot.datasets.synthetic.task_objects import ALL_CATEGORIES

    names = _csv(categories)
    unknown = [n for n in names or [] if n not in ALL_CATEGORIES]
    if unknown:
        raise InputError(None, f"unknown categories: {', '.join(unknown)} (known: {', '.join(ALL_CATEGORIES)})")
    if instances < 1 or held_out_instances < 1:
        raise InputError(None, "--instances and --held-out-instances must be at least 1")
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    t0 = time.perf_counter()
    with counter_progress("generating") as report:
        root = generate_dataset(out, names, instances, held_out_instances, seed, report)
    typer.echo(f"dataset written to {root} in {time.perf_counter() - t0:.0f} s "
               f"({len(names or CATEGORIES)} categories; splits in {root}/{{train,val,test}}_files.txt)")


def synthetic_root(seed: int, instances: int, held_out_instances: int) -> Path:
    from demo2robot.cache import cache_dir
    from demo2robot.datasets.synthetic.generate import GENERATOR_VERSION

    base = cache_dir() or Path("outputs")
    return base / "datasets" / f"synthetic-v{GENERATOR_VERSION}-s{seed}-n{instances}-h{held_out_instances}"


@app.command()
def bench(
    suite: str = typer.Option("synthetic", metavar="synthetic|densecorr3d|tasks", help="synthetic | densecorr3d (ignored with --pairs) | tasks (the six "
                                                "recipes end to end in physics, fresh targets)"),
    root: Optional[Path] = typer.Option(None, metavar="DIR", help="dataset root for --suite densecorr3d (or a synthetic set)"),
    pairs: Optional[Path] = typer.Option(None, metavar="FILE", help="pair list: 'source target source_gt target_gt \\[name]' per line"),  # \\[: Rich markup would drop [name]
    quick: bool = typer.Option(False, help="4 categories (1 held out), 4 test instances each"),
    categories: Optional[str] = typer.Option(None, metavar="A,B", help="comma-separated categories to run"),
    methods: Optional[str] = typer.Option(None, metavar="A,B", help="comma-separated: demo2robot, pyfm, nn, hungarian, or any --ablation row by name \\[default: all four; pyfm when pyFM is installed]"),
    ablation: bool = typer.Option(False, help="also run the ablations (fmap terms, refiner, upsampling, features)"),
    features: FeaturesOpt = "auto",
    weights: WeightsOpt = None,
    checkpoint: CheckpointOpt = None,
    no_refiner: NoRefinerOpt = False,
    upsample: UpsampleOpt = "bilinear",
    json_out: Optional[Path] = typer.Option(None, "--json", metavar="FILE", help="write the report as JSON"),
    markdown_out: Optional[Path] = typer.Option(None, "--markdown", metavar="FILE", help="write the table as Markdown"),
    plot: Optional[Path] = typer.Option(None, metavar="PNG", help="write accuracy-vs-threshold curves (.png)"),
    seed: int = typer.Option(0, metavar="N", help="synthetic dataset seed (tasks: the trials' seed)"),
    instances: int = typer.Option(8, metavar="N", help="synthetic instances per category"),
    trials: Optional[int] = typer.Option(None, metavar="N", help="tasks: trials per task (default 10; 3 with --quick)"),
    tasks: Optional[str] = typer.Option(None, metavar="A,B", help="tasks: comma-separated task names (default: all six)"),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", metavar="N", help="tasks: trials run at once, each in its own process (default: one per core, 2 GiB of memory each; --jobs 1 reproduces a serial run exactly)"),
) -> None:
    """Score correspondence methods on a suite: Err and AUC per category, All, Held-out. With --suite
    tasks: the simulated task success rate per task, with each failure put down to a stage."""
    if suite == "tasks" and pairs is None:
        return _bench_tasks(tasks, trials or (3 if quick else 10), seed, json_out, markdown_out, jobs)
    from demo2robot.datasets.densecorr3d import DenseCorr3D
    from demo2robot.datasets.synthetic.generate import generate_dataset
    from demo2robot.evaluation.bench import QUICK_CATEGORIES, QUICK_INSTANCES, run_dataset, run_pairs
    from demo2robot.evaluation.methods import build_methods
    from demo2robot.evaluation.metrics import AUC_THRESHOLDS
    from demo2robot.evaluation.report import markdown, rich_table, write_json, write_text
    from demo2robot.matching.matcher import MatchConfig
    from demo2robot.viz.curves import plot_accuracy_curves

    from demo2robot.evaluation.methods import pyfm_installed
    left_out = methods is None and not pyfm_installed()  # said with the results, not before a possible error
    if methods is None:
        methods = "demo2robot,nn,hungarian" if left_out else "demo2robot,pyfm,nn,hungarian"
    fc = feature_config(features, weights, checkpoint, no_refiner, upsample, 5, 384, "base")
    config = MatchConfig(vertices=None if pairs is None else 2000, features=fc)
    try:
        chosen = build_methods(_csv(methods) or [], ablation, config)
    except ValueError as exc:
        raise InputError(None, str(exc)) from None
    for path, suffix in ((json_out, ".json"), (markdown_out, ".md"), (plot, ".png")):
        if path is not None:
            _check_output(path, suffix)
    cats = _csv(categories)
    t0 = time.perf_counter()
    with counter_progress("bench") as report:
        if pairs is not None:
            result = run_pairs(pairs, chosen, config, report)
        elif suite == "synthetic":
            held = 6
            data_root = root or synthetic_root(seed, instances, held)
            if quick and not cats:
                cats = list(QUICK_CATEGORIES)
            generate_dataset(data_root, cats, instances, held, seed, lambda s: report(f"generating {s}"))
            result = run_dataset("synthetic-quick" if quick else "synthetic", DenseCorr3D(data_root), chosen, config,
                                 cats, QUICK_INSTANCES if quick else None, report)
        elif suite == "densecorr3d":
            if root is None:
                raise InputError(None, "--suite densecorr3d needs --root DIR")
            try:
                result = run_dataset("densecorr3d", DenseCorr3D(root), chosen, config, cats,
                                     QUICK_INSTANCES if quick else None, report)
            except ValueError as exc:
                raise InputError(root, str(exc)) from None
        else:
            raise InputError(None, f"--suite must be synthetic or densecorr3d (got '{suite}')")
    # results on stdout (`bench > results.txt` keeps them), progress and logs on stderr
    wide = Console(width=max(err.width, 40 + 22 * len(chosen)))  # never wrap the table's cells
    wide.print(rich_table(result))
    if left_out:
        err.print("demo2robot: warning: pyFM is not installed, so the pyfm peer was left out "
                  "(pip install -e '.[bench]' adds it)", markup=False)
    err.print(f"{time.perf_counter() - t0:.0f} s in all")
    if json_out:
        typer.echo(f"json: {write_json(result.report, json_out)}")
    if markdown_out:
        typer.echo(f"markdown: {write_text(markdown_out, markdown(result))}")
    if plot:
        typer.echo(f"plot: {plot_accuracy_curves(result.curves, AUC_THRESHOLDS, plot, result.report.suite)}")


def _bench_tasks(tasks: Optional[str], trials: int, seed: int, json_out: Optional[Path],
                 markdown_out: Optional[Path], jobs: Optional[int]) -> None:
    from demo2robot.evaluation.report import write_text
    from demo2robot.evaluation.tasks_bench import default_jobs, markdown, rich_table, run_suite, write_report
    from demo2robot.simulation.tasks import TASKS
    names = list(dict.fromkeys(_csv(tasks) or TASKS))
    unknown = [n for n in names if n not in TASKS]
    if unknown:
        raise InputError(None, f"--tasks: unknown task {unknown[0]!r} (known: {', '.join(TASKS)})")
    if trials < 1:
        raise InputError(None, "--trials must be at least 1")
    if jobs is not None and jobs < 1:
        raise InputError(None, "--jobs must be at least 1")
    jobs = min(jobs or default_jobs(), trials * len(names))
    for path, suffix in ((json_out, ".json"), (markdown_out, ".md")):
        if path is not None:
            _check_output(path, suffix)
    t0 = time.perf_counter()
    with counter_progress("bench --suite tasks") as report:
        suite = run_suite(names, trials, seed, report, jobs, setup_logging)
    data = suite.report()
    data["seconds"] = round(time.perf_counter() - t0, 1)
    data["jobs"] = jobs
    Console(width=max(err.width, 110)).print(rich_table(data))
    err.print(f"{data['seconds']:.0f} s in all, {jobs} trial(s) at a time; physics stepped at {data['overall']['physics_realtime_factor']}x real time")
    if json_out:
        typer.echo(f"json: {write_report(data, json_out)}")
    if markdown_out:
        typer.echo(f"markdown: {write_text(markdown_out, markdown(data))}")


@app.command()
def record(
    out: Path = typer.Option(..., "--out", "-o", metavar="FILE.mcap", help="MCAP file to write"),
    camera: str = typer.Option("sim", metavar="sim|realsense", help="realsense | sim"),
    seconds: Optional[float] = typer.Option(None, metavar="S", help="stop after this long (at --fps)"),
    frames: Optional[int] = typer.Option(None, metavar="N", help="stop after this many frames"),
    fps: Optional[float] = typer.Option(None, metavar="FPS", help="frame rate (sim: the stamps' spacing, default 10; realsense: a mode the device offers, default 30)"),
    scene: str = typer.Option("banana", metavar="NAME", help="sim scene: banana, one of the six task names, charuco (wrist hand-eye views) or charuco_static (fixed camera, board on the arm)"),
    task: Optional[str] = typer.Option(None, metavar="NAME", help="task name for the metadata (default: the scene's task)"),
    role: str = typer.Option("demo", metavar="demo|target", help="sim: demo (scan orbit, then the hand) | target (orbit scan only)"),
    color_format: Optional[str] = typer.Option(None, metavar="jpeg|png|rgb8", help="jpeg | png | rgb8 (default jpeg; png with --arm-pose: calibration views want lossless corners)"),
    tf: Optional[bool] = typer.Option(None, "--tf/--no-tf", help="sim: publish /tf camera poses (default: targets)"),
    scan_frames: int = typer.Option(20, metavar="N", help="sim: frames of the orbit scan"),
    seed: int = typer.Option(0, metavar="N", help="sim: noise seed"),
    arm_pose: Optional[str] = typer.Option(None, "--arm-pose", metavar="NAME=ADDRESS", help="realsense: NAME=ADDRESS of a UR whose flange pose goes on /arm/tool_pose with each frame (hand-eye views; read only, nothing moves)"),
    calib: Path = typer.Option(Path("calib/dual_arm.yaml"), "--calib", metavar="FILE.yaml", help="with --arm-pose: the calibration that names the arm's model"),
    serial: Optional[str] = typer.Option(None, "--serial", metavar="SERIAL", help="realsense: the camera's serial number (default: the first one enumerated)"),
    width: int = typer.Option(640, "--width", metavar="PX", help="realsense: colour width (depth is chosen separately and aligned to colour)"),
    height: int = typer.Option(480, "--height", metavar="PX", help="realsense: colour height"),
) -> None:
    """Record RGB-D into MCAP (Foxglove schemas). Ctrl-C or SIGTERM finishes the file properly."""
    import signal

    from demo2robot.simulation.tasks import SCENES

    if out.suffix.lower() != ".mcap":
        raise InputError(out, "output file must end in .mcap")
    if color_format is None:
        color_format = "png" if arm_pose else "jpeg"
    if fps is None:
        fps = 30.0 if camera == "realsense" else 10.0
    if camera == "realsense" and fps != int(fps):
        raise InputError(None, f"--fps must be a whole number of frames per second for a RealSense, not {fps:g}")
    if color_format not in ("jpeg", "png", "rgb8"):
        raise InputError(None, f"--color-format must be jpeg, png or rgb8, not {color_format!r}")
    if fps <= 0 or (frames is not None and frames < 1) or (seconds is not None and seconds <= 0):
        raise InputError(None, "--fps, --frames and --seconds must be positive")
    limit = frames if frames is not None else (int(round(seconds * fps)) if seconds is not None else None)
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signal.Signals(signum).name

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.perf_counter()
    try:
        with counter_progress("recording") as report:

            def progress(k, n):
                report(f"frame {k}" + (f"/{n}" if n else ""))

            if camera == "sim" and scene in ("charuco", "charuco_static"):
                from demo2robot.simulation.charuco_scene import record_charuco
                n = record_charuco(out, frames=limit or 14, fps=fps, seed=seed,
                                   should_stop=lambda: stop["signal"] is not None, progress=progress,
                                   mount="static" if scene == "charuco_static" else "wrist")
            elif camera == "sim":
                from demo2robot.simulation.record import SimConfig, record_sim
                if scene not in SCENES:
                    raise InputError(None, f"unknown scene {scene!r} (known: {', '.join(SCENES)}, charuco, charuco_static)")
                if role not in ("demo", "target"):
                    raise InputError(None, f"--role must be demo or target, not {role!r}")
                cfg = SimConfig(scene=scene, role=role, scan_frames=scan_frames, fps=fps, max_frames=limit,
                                color_format=color_format, camera_tf=tf, seed=seed)
                n = record_sim(out, cfg, lambda: stop["signal"] is not None, progress)
            elif camera == "realsense":
                from demo2robot.io.realsense import record_realsense
                with _flange_pose(arm_pose, calib) as pose:
                    n = record_realsense(out, limit, int(fps), task or "", lambda: stop["signal"] is not None,
                                         progress, width=width, height=height, serial=serial,
                                         color_format=color_format, arm_pose=pose)
            else:
                raise InputError(None, f"unknown camera {camera!r} (realsense or sim)")
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    how = f" (stopped by {stop['signal']})" if stop["signal"] else ""
    typer.echo(f"wrote {n} frames to {out} in {time.perf_counter() - t0:.1f} s{how}")


@contextmanager
def _flange_pose(arm_pose: Optional[str], calib: Path) -> Iterator:
    """The UR flange-pose reader for `record --arm-pose`, or None."""
    if arm_pose is None:
        yield None
        return
    from demo2robot.robot.arms.ur import URFlangePose
    from demo2robot.robot.calibration import load_calibration
    name, _, host = arm_pose.partition("=")
    cal = load_calibration(calib)
    if not host or name not in cal.arms or cal.arms[name].model == "a1":
        raise InputError(calib, f"--arm-pose {arm_pose!r}: needs NAME=ADDRESS of a UR arm in this calibration "
                                f"(it has {', '.join(cal.arms)})")
    reader = URFlangePose(host, cal.arms[name])
    try:
        yield reader
    finally:
        reader.close()


def _perception_config(hands: str, odometry: str, no_tf: bool, camera: str = "auto"):
    from dataclasses import replace

    from demo2robot.perception.frames import PerceptionConfig
    from demo2robot.perception.odometry import OdometryConfig

    if odometry not in ("rgbd", "kiss-icp"):
        raise InputError(None, f"--odometry must be rgbd or kiss-icp, not {odometry!r}")
    if hands not in ("auto", "skin", "mediapipe"):
        raise InputError(None, f"--hands must be auto, mediapipe or skin, not {hands!r}")
    if camera not in ("auto", "static", "moving"):
        raise InputError(None, f"--camera must be auto, static or moving, not {camera!r}")
    return replace(PerceptionConfig(), hands=hands, camera=camera, odometry=OdometryConfig(method=odometry),
                   use_tf=not no_tf)


def _print_perception_summary(report, templates: list, contacts: list, what: str = "template") -> None:
    """The short summary a person reads before trusting the result, and one line per warning."""
    kept = [v for v in report.objects if v.kept]
    left = [v for v in report.objects if not v.kept and v.points >= 150]
    err.print(f"demo2robot: camera {report.camera}; hands: {report.hands} (landmarks in {report.landmark_frames} "
              f"frames); table tolerance {report.table_tolerance * 1000:.1f} mm (surface departs "
              f"{report.table_departure * 1000:.0f} mm from a plane)", markup=False)
    err.print(f"demo2robot: objects: {len(kept)} kept ({'; '.join(v.describe() for v in kept) or 'none'})"
              + (f"; left out: {'; '.join(v.describe() for v in left)}" if left else ""), markup=False)
    for k, m in enumerate(templates):
        size = float(np.ptp(m.vertices, axis=0).max()) if m.n_vertices else 0.0
        err.print(f"demo2robot: {what} {k}: {m.n_vertices} vertices, {size * 100:.1f} cm across", markup=False)
    for c in contacts:
        err.print(f"demo2robot: contact {c.index} on template {c.object}: frames {c.frames[0]}-{c.frames[1]}, "
                  f"confidence {c.confidence:.2f}", markup=False)
    for w in report.warnings:
        err.print(f"demo2robot: warning: {w}", markup=False)


def _parse_pick(pick: str | None) -> tuple[float, float] | None:
    if pick is None:
        return None
    try:
        x, y = (float(v) for v in pick.split(","))
    except ValueError:
        raise InputError(None, f"--pick must be X,Y in pixels, not {pick!r}") from None
    return x, y


@contextmanager
def _stages(description: str) -> Iterator:
    """counter_progress for the perception stages' (stage, k, n) reports."""
    with counter_progress(description) as report:
        yield lambda stage, k, n: report(f"{stage} {k}/{n}")


# the input options of every command that reads a recording (convert, demo, scan): io/formats/
ColorTopicOpt = Annotated[Optional[str], typer.Option("--color-topic", metavar="TOPIC", help="ROS bag: colour image topic "
                                                      "(default: found by type and name)")]
DepthTopicOpt = Annotated[Optional[str], typer.Option("--depth-topic", metavar="TOPIC", help="ROS bag: depth image topic")]
InfoTopicOpt = Annotated[Optional[str], typer.Option("--info-topic", metavar="TOPIC", help="ROS bag: the colour camera_info topic")]
IntrinsicsOpt = Annotated[Optional[str], typer.Option("--intrinsics", metavar="FX,FY,CX,CY|FILE", help="fx,fy,cx,cy or an intrinsics "
                                                      ".json/.yaml (frame folders without one; replaces camera_info)")]
DepthScaleOpt = Annotated[Optional[float], typer.Option("--depth-scale", metavar="M", help="metres per 16-bit depth unit "
                                                        "(default: the format's own, 0.001; TUM 0.0002)")]
FpsOpt = Annotated[Optional[float], typer.Option("--fps", metavar="FPS", help="frame rate for the stamps of a frame folder (30)")]
INPUT_HELP = "recording: demo2robot .mcap, ROS 2 bag (.mcap or folder), ROS 1 / RealSense .bag, or a folder of frames"


def _open_input(path: Path, color_topic: Optional[str], depth_topic: Optional[str], info_topic: Optional[str],
                intrinsics: Optional[str], depth_scale: Optional[float], fps: Optional[float]):
    from demo2robot.io.formats import TopicChoice, open_recording
    return open_recording(path, TopicChoice(color_topic, depth_topic, info_topic), intrinsics, depth_scale, fps)


@app.command()
def convert(
    source: Path = typer.Argument(..., metavar="INPUT", help=INPUT_HELP),
    out: Path = typer.Option(..., "--out", "-o", metavar="FILE.mcap", help="demo2robot recording to write (.mcap)"),
    color_format: str = typer.Option("png", metavar="png|jpeg|rgb8", help="colour in the output: png (lossless) | jpeg | rgb8"),
    color_topic: ColorTopicOpt = None, depth_topic: DepthTopicOpt = None, info_topic: InfoTopicOpt = None,
    intrinsics: IntrinsicsOpt = None, depth_scale: DepthScaleOpt = None, fps: FpsOpt = None,
) -> None:
    """Any supported RGB-D input as the project's own MCAP recording (written only when complete)."""
    from demo2robot.io.formats import write_recording

    _check_output(out, ".mcap")
    if color_format not in ("png", "jpeg", "rgb8"):
        raise InputError(None, f"--color-format must be png, jpeg or rgb8, not {color_format!r}")
    if out.resolve() == source.resolve():
        raise InputError(out, "is the input; give another output file")
    t0 = time.perf_counter()
    rec = _open_input(source, color_topic, depth_topic, info_topic, intrinsics, depth_scale, fps)
    write_recording(rec, out, color_format)
    i = rec.intrinsics
    typer.echo(f"{len(rec.frames)} frames {i.width}x{i.height} ({rec.metadata.extra.get('source_format', 'demo2robot')})"
               f" -> {out} ({time.perf_counter() - t0:.1f} s)")


@app.command()
def demo(
    recording: Path = typer.Argument(..., metavar="INPUT", help=INPUT_HELP),
    out: Path = typer.Option(..., "--out", "-o", metavar="DIR", help="folder for template.ply, contacts.json, contacts.png"),
    hands: str = typer.Option("auto", metavar="auto|mediapipe|skin", help="hand detector: auto (MediaPipe landmarks + a skin model learned "
                                           "from them, else the fixed colour box) | mediapipe | skin"),
    camera: str = typer.Option("auto", metavar="auto|static|moving", help="auto (detect a fixed camera: no odometry) | static | moving"),
    odometry: str = typer.Option("rgbd", metavar="rgbd|kiss-icp", help="camera motion without /tf: rgbd (open3d) | kiss-icp"),
    no_tf: bool = typer.Option(False, "--no-tf", help="ignore /tf camera poses, use odometry"),
    strict: bool = typer.Option(False, "--strict", help="exit with code 3 when the summary has warnings"),
    as_json: bool = typer.Option(False, "--json", help="print contacts.json to stdout"),
    color_topic: ColorTopicOpt = None, depth_topic: DepthTopicOpt = None, info_topic: InfoTopicOpt = None,
    intrinsics: IntrinsicsOpt = None, depth_scale: DepthScaleOpt = None, fps: FpsOpt = None,
) -> None:
    """Hand-object contacts of a human demo, traced back to the first frame, and the fused template mesh."""
    from demo2robot.perception.demo import process_demo
    from demo2robot.perception.outputs import write_demo

    config = _perception_config(hands, odometry, no_tf, camera)
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    t0 = time.perf_counter()
    rec = _open_input(recording, color_topic, depth_topic, info_topic, intrinsics, depth_scale, fps)
    if rec.truncated:
        err.print(f"demo2robot: warning: {recording} has no MCAP footer (recording was killed); "
                  f"using its {len(rec.frames)} complete frames", markup=False)
    with _stages("demo") as report:
        result = process_demo(rec, config, report)
    summary = write_demo(result, out, rec.intrinsics)
    _print_perception_summary(result.report, result.templates, result.contacts)
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
    else:
        poses = {"/tf": "/tf", "static": "fixed camera"}.get(result.report.camera, odometry)
        typer.echo(f"{len(result.contacts)} contacts on {len(result.templates)} template(s) -> {out} "
                   f"({time.perf_counter() - t0:.1f} s; poses: {poses})")
    if strict and result.report.warnings:
        err.print(f"demo2robot: --strict: {len(result.report.warnings)} warning(s); the outputs are written "
                  "but flagged (contacts.json 'warnings')", markup=False)
        raise typer.Exit(3)


@app.command()
def scan(
    recording: Path = typer.Argument(..., metavar="INPUT", help=INPUT_HELP),
    out: Path = typer.Option(..., "--out", "-o", metavar="PLY", help="target mesh to write (.ply)"),
    all_objects: bool = typer.Option(False, "--all", help="also write every other object as <out>_<k>.ply"),
    odometry: str = typer.Option("rgbd", metavar="rgbd|kiss-icp", help="camera motion without /tf: rgbd (open3d) | kiss-icp"),
    no_tf: bool = typer.Option(False, "--no-tf", help="ignore /tf camera poses, use odometry"),
    camera: str = typer.Option("auto", metavar="auto|static|moving", help="auto (detect a fixed camera: no odometry) | static | moving"),
    pick: str = typer.Option(None, metavar="X,Y", help="X,Y: the target is the object under this pixel of the first frame "
                                        "(default: where the camera looked; from one viewpoint, the image centre)"),
    color_topic: ColorTopicOpt = None, depth_topic: DepthTopicOpt = None, info_topic: InfoTopicOpt = None,
    intrinsics: IntrinsicsOpt = None, depth_scale: DepthScaleOpt = None, fps: FpsOpt = None,
) -> None:
    """Fuse the scanned target object (camera poses from /tf when the recording has them)."""
    from demo2robot.perception.outputs import write_scan
    from demo2robot.perception.scan import process_scan

    _check_output(out, ".ply")
    config = _perception_config("auto", odometry, no_tf, camera)
    picked = _parse_pick(pick)
    t0 = time.perf_counter()
    rec = _open_input(recording, color_topic, depth_topic, info_topic, intrinsics, depth_scale, fps)
    with _stages("scan") as report:
        result = process_scan(rec, config, report, picked)
    paths = write_scan(result, out, all_objects)
    from demo2robot.viz.scan import render_scan
    paths.append(render_scan(result, out.with_suffix(".png")))
    _print_perception_summary(result.report, [result.target], [], "target")
    typer.echo(f"target: {result.target.n_vertices} vertices in frame {result.frame!r} -> "
               f"{', '.join(map(str, paths))} ({len(result.objects)} object(s), {time.perf_counter() - t0:.1f} s)")


ARM_HELP = "NAME=ADDRESS of a real arm: a UR's IP, the A1's ROS 2 domain (a1=ros2 or a1=ros2:N)"


@app.command()
def execute(
    recipe: Path = typer.Argument(..., metavar="RECIPE.yaml", help="task recipe (recipes/*.yaml)"),
    dry_run: bool = typer.Option(False, "--dry-run", help="simulated arms; nothing moves"),
    sim: Optional[str] = typer.Option(None, "--sim", metavar="physics",
                                      help="physics: stream the commands into a MuJoCo scene and check the "
                                           "recipe's success criteria (nothing real moves)"),
    arm_ip: list[str] = typer.Option([], "--arm", "--arm-ip", metavar="NAME=ADDRESS", help=ARM_HELP + " (each arm the recipe uses)"),
    yes: bool = typer.Option(False, "--yes", help="do not ask before moving real arms"),
    log: Optional[Path] = typer.Option(None, "--log", metavar="FILE.mcap", help="run log (.mcap); default outputs/<task>/run.mcap"),
    as_json: bool = typer.Option(False, "--json", help="print the run summary as JSON"),
) -> None:
    """The whole workflow: demo -> scan -> match -> keypoints -> grasps -> IK -> plan -> check -> stream.

    Exit code 3: the run stopped after motion began, or (--sim physics) a success criterion failed."""
    from demo2robot.recipes.validate import check_recipe

    if sim not in (None, "physics"):
        raise InputError(None, f"--sim must be 'physics' (got {sim!r}; --dry-run is the kinematic check)")
    if sim and arm_ip:
        raise InputError(None, "--sim physics moves no real arm: drop --arm")
    checked = check_recipe(recipe)  # the recipe and its calibration, every problem at once
    rec, cal = checked.recipe, checked.calibration
    # only now the planning stack (4 s of imports): a recipe's mistakes are said in a second
    from demo2robot.recipes.executor import plan_recipe
    from demo2robot.recipes.run import RunAborted, execute_plan, prepare_run, summary
    from demo2robot.robot.arms.connect import close_arms, connect_arms, parse_arm_addresses
    from demo2robot.robot.planner import arm_setup
    from demo2robot.viz.execution import render_plan
    from demo2robot.viz.foxglove_layout import write_run_layout
    used = sorted({s.arm for s in rec.steps})
    addresses = parse_arm_addresses(arm_ip, {a: arm_setup(a, cal) for a in used})
    log = log or Path("outputs") / rec.task / ("physics.mcap" if sim else "run.mcap")
    if log.suffix.lower() != ".mcap":
        raise InputError(log, "run log must end in .mcap")
    if sim:
        return _execute_physics(rec, cal, log, as_json, checked.demo)
    if not dry_run:
        missing = [a for a in used if a not in addresses]
        if missing:
            raise InputError(None, f"real arms need an address: --arm {missing[0]}=ADDRESS (or use --dry-run)")
    t0 = time.perf_counter()
    with counter_progress("execute") as report:
        plan = plan_recipe(rec, cal, report, checked.demo)  # every sample of every arm is checked here
    arms = connect_arms(plan.arms, addresses, dry_run)  # reading only: nothing moves yet
    try:
        start = prepare_run(plan, cal, arms)  # actual states; checked moves to the plan's start
        if not dry_run:
            _print_states(start)
        if start.problems:
            raise InputError(None, f"refused before any motion: {'; '.join(start.problems)}")
        if not dry_run and not yes:
            first = "".join(f" {n} first moves {t.duration:.1f} s to the plan's start;" for n, t in start.moves.items())
            if not typer.confirm(f"Move {', '.join(used)} ({plan.duration:.1f} s of motion;{first} grippers activate)?",
                                 default=False, err=True):
                raise InputError(None, "not confirmed: nothing moved")
        # the log's clock is the wall clock (Foxglove shows dates; a run log at 0 shows 1970)
        reports = execute_plan(plan, arms, log, start, start_ns=time.time_ns())
    except RunAborted as exc:
        err.print(f"demo2robot: aborted: {exc}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(3)
    finally:
        for problem in close_arms(arms):
            err.print(f"demo2robot: warning: closing {problem}", markup=False)
    picture = render_plan(plan, log.with_name("summary.png"))
    layout = write_run_layout(log.with_suffix(".layout.json"), {n: a.robot.nq for n, a in plan.arms.items()},
                              plan.scan.frame)
    data = summary(plan, reports, log)
    data["picture"], data["layout"] = str(picture), str(layout)
    if as_json:
        typer.echo(json.dumps(data, indent=2))
    else:
        arms_text = ", ".join(f"{n}: {r.samples} commands at {r.rate_hz:g} Hz, peak {100 * r.peak_velocity_fraction:.0f}% "
                              f"of its velocity limit" for n, r in reports.items())
        typer.echo(f"{rec.task}: {'dry run' if dry_run else 'executed'} in {time.perf_counter() - t0:.1f} s; "
                   f"{arms_text}; log {log} (Foxglove layout {layout}), picture {picture}")


def _execute_physics(rec, cal, log: Path, as_json: bool, demo=None) -> None:
    from demo2robot.physics.run import run_physics
    from demo2robot.recipes.executor import plan_recipe
    from demo2robot.recipes.run import summary
    from demo2robot.viz.foxglove_layout import write_run_layout
    if not rec.success:
        err.print(f"demo2robot: warning: {rec.source.name} has no success: block; the physics run checks only "
                  "that the arms get through it", markup=False)
    from demo2robot.physics.run import check_names, ground_truth_objects
    truth = ground_truth_objects(rec.path(rec.target), rec)
    if truth is not None:  # before the long stages: a misnamed object or part fails at once
        check_names(rec, truth)
    t0 = time.perf_counter()
    with counter_progress("execute --sim physics") as report:
        plan = plan_recipe(rec, cal, report, demo)
        report("physics")
        outcome = run_physics(plan, cal, rec.path(rec.target), log, start_ns=time.time_ns(),
                              strip=log.with_name(log.stem + "_strip.png"))
    layout = write_run_layout(log.with_suffix(".layout.json"), {n: a.robot.nq for n, a in plan.arms.items()},
                              plan.scan.frame)
    data = summary(plan, {}, log)
    data.pop("arms")
    data["layout"], data["physics"] = str(layout), outcome.as_dict()
    if as_json:
        typer.echo(json.dumps(data, indent=2))
    else:
        unchecked = sum(r.ok is None for r in outcome.results)
        lines = [f"{rec.task}: physics run ({outcome.source}) {'SUCCEEDED' if outcome.success else 'FAILED'}"
                 f"{f' ({unchecked} of {len(outcome.results)} criteria could not be checked)' if unchecked else ''} in "
                 f"{time.perf_counter() - t0:.1f} s ({outcome.sim_seconds:.1f} s simulated, "
                 f"{outcome.realtime_factor:.0f}x real time)"]
        if outcome.aborted:
            lines.append(f"  stopped: {outcome.aborted}")
        for r in outcome.results:
            mark = {True: "ok  ", False: "FAIL", None: "n/a "}[r.ok]
            lines.append(f"  {mark} {r.criterion}: {r.detail}")
        lines.append(f"  log {log} (Foxglove layout {layout})" + (f", pictures {outcome.picture}" if outcome.picture else ""))
        typer.echo("\n".join(lines))
    if not outcome.success:
        sys.exit(3)


def _print_states(start) -> None:
    """Each arm's state as read before any motion (stderr: stdout may carry --json)."""
    for name, state in start.states.items():
        err.print(f"{name}:", markup=False)
        for key, value in state.facts.items():
            err.print(f"  {key}: {value}", markup=False, highlight=False)
        err.print(f"  joints (deg): {np.round(np.degrees(state.q), 1).tolist()}", markup=False, highlight=False)
        err.print(f"  gripper: {state.gripper}", markup=False, highlight=False)
        if name in start.moves:
            err.print(f"  to the start: a checked {start.moves[name].duration:.1f} s move", markup=False)
        for p in state.problems:
            err.print(f"  REFUSED: {p}", markup=False, highlight=False)


arms_app = ReadableTyper(no_args_is_help=True, help="Real arms: check them before the first run.")
app.add_typer(arms_app, name="arms")


@arms_app.command("check")
def arms_check(
    calib: Path = typer.Option(..., "--calib", metavar="FILE.yaml", help="calibration YAML (calib/dual_arm.yaml)"),
    arm_ip: list[str] = typer.Option(..., "--arm", "--arm-ip", metavar="NAME=ADDRESS", help=ARM_HELP),
) -> None:
    """Connect, read each arm's controller, rate, safety mode, joints vs home and gripper, and say what
    `execute` would refuse. Nothing moves and nothing takes control."""
    from demo2robot.recipes.run import prepare_start
    from demo2robot.robot.arms.connect import close_arms, connect_arms, parse_arm_addresses
    from demo2robot.robot.calibration import load_calibration
    from demo2robot.robot.planner import arm_setup

    cal = load_calibration(calib)
    names = [item.partition("=")[0] for item in arm_ip]
    unknown = [n for n in names if n not in cal.arms]
    if unknown:
        raise InputError(calib, f"has no arm {unknown[0]!r} (it has {', '.join(cal.arms)})")
    setups = {n: arm_setup(n, cal) for n in names}
    addresses = parse_arm_addresses(arm_ip, setups)
    arms = connect_arms(setups, addresses, dry_run=False)
    try:
        start = prepare_start(setups, {n: np.array(s.cal.home) for n, s in setups.items()}, cal, arms)
    finally:
        close_arms(arms)
    for name, state in start.states.items():
        typer.echo(f"{name}:")
        for key, value in state.facts.items():
            typer.echo(f"  {key}: {value}")
        off = np.degrees(np.abs(state.q - np.array(setups[name].cal.home)))
        typer.echo(f"  joints (deg): {np.round(np.degrees(state.q), 1).tolist()}; "
                   f"from home: up to {np.nanmax(off) if np.isfinite(off).any() else float('nan'):.1f} deg")
        typer.echo(f"  gripper: {state.gripper}")
        if name in start.moves:
            typer.echo(f"  execute would first move it home: a checked {start.moves[name].duration:.1f} s move")
    if start.problems:
        for p in start.problems:
            typer.echo(f"REFUSED: {p}")
        raise InputError(None, f"{len(start.problems)} problem(s) would refuse a run (listed above)")
    typer.echo("ready: nothing here would refuse a run")


@app.command()
def calibrate(
    mcap: Path = typer.Option(..., "--mcap", metavar="FILE.mcap", help="recording of ChArUco views with /arm/tool_pose"),
    calib: Path = typer.Option(..., "--calib", metavar="FILE.yaml", help="calibration YAML to start from"),
    arm: str = typer.Option(..., "--arm", metavar="NAME", help="the arm that carries the camera (wrist) or the board (static)"),
    out: Path = typer.Option(..., "--out", "-o", metavar="FILE.yaml", help="calibration YAML to write (camera_to_flange or camera_to_base set)"),
    method: str = typer.Option("park", metavar="park|tsai|daniilidis", help="calibrateHandEye method: park | tsai | daniilidis"),
    mount: str = typer.Option("wrist", metavar="wrist|static", help="wrist: camera on the flange, board still | static: camera still, board on the flange"),
    squares: str = typer.Option("7x5", "--squares", metavar="COLSxROWS", help="board: squares as COLUMNSxROWS"),
    square: float = typer.Option(0.03, "--square", metavar="M", help="board: square side in metres"),
    marker: float = typer.Option(0.022, "--marker", metavar="M", help="board: ArUco marker side in metres"),
    dictionary: str = typer.Option("DICT_5X5_100", "--dict", metavar="NAME", help="board: OpenCV ArUco dictionary"),
    legacy_pattern: bool = typer.Option(False, "--legacy-pattern", help="board: printed by OpenCV < 4.6 (or calib.io) with an even row count"),
) -> None:
    """Hand-eye calibration (OpenCV calibrateHandEye) from ChArUco views: a wrist camera, or a fixed one.
    Record the views with lossless colour (`record --color-format png`, the default with --arm-pose)."""
    from demo2robot.io.recording import read_recording
    from demo2robot.perception.handeye import hand_eye
    from demo2robot.robot.calibration import Pose, load_calibration, save_calibration

    spec = _board_spec(squares, square, marker, dictionary, legacy_pattern)
    if method not in ("park", "tsai", "daniilidis"):
        raise InputError(None, f"--method must be park, tsai or daniilidis, not {method!r}")
    if mount not in ("wrist", "static"):
        raise InputError(None, f"--mount must be wrist or static, not {mount!r}")
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise InputError(out, "output file must end in .yaml")
    cal = load_calibration(calib)
    if arm not in cal.arms:
        raise InputError(calib, f"has no arm {arm!r} (it has {', '.join(cal.arms)})")
    result = hand_eye(read_recording(mcap), spec=spec, method=method, mount=mount)
    if mount == "wrist":
        cal.arms[arm].camera_to_flange = Pose.of(result.T)
    else:
        cal.arms[arm].camera_to_base = Pose.of(result.T)
    save_calibration(cal, out)
    where = "on the flange" if mount == "wrist" else "in the base frame"
    typer.echo(f"{arm}: camera at {np.round(1000 * result.T[:3, 3], 1).tolist()} mm {where} from {result.views} views "
               f"(board position spread {result.spread_mm:.2f} mm) -> {out}")


def _board_spec(squares: str, square: float, marker: float, dictionary: str, legacy: bool):
    """The ChArUco board of `calibrate`'s options (defaults: BoardSpec's), checked before any work."""
    import cv2

    from demo2robot.perception.charuco import BoardSpec

    cols, _, rows = squares.lower().partition("x")
    if not (cols.isdigit() and rows.isdigit()) or int(cols) < 2 or int(rows) < 2:
        raise InputError(None, f"--squares must be COLUMNSxROWS with at least 2 of each (e.g. 7x5), not {squares!r}")
    if not 0 < marker < square:
        raise InputError(None, f"--marker ({marker:g} m) must be positive and smaller than --square ({square:g} m)")
    if not dictionary.startswith("DICT_") or not hasattr(cv2.aruco, dictionary):
        raise InputError(None, f"--dict {dictionary!r} is not an OpenCV ArUco dictionary (e.g. DICT_5X5_100, DICT_4X4_50)")

    return BoardSpec(squares=(int(cols), int(rows)), square=float(square), marker=float(marker),
                     dictionary=dictionary, legacy=legacy)


@app.command("show-map")
def show_map(
    source: Path = typer.Argument(..., metavar="SOURCE", help="source mesh"),
    target: Path = typer.Argument(..., metavar="TARGET", help="target mesh"),
    map_file: Path = typer.Argument(..., metavar="MAP.npz", help="map written by `demo2robot match`"),
    out: Path = typer.Option(..., "--out", "-o", metavar="PNG", help="picture to write (.png)"),
    keypoints: Optional[str] = typer.Option(None, metavar="I,J,K", help="comma-separated source vertex indices to mark on both meshes"),
) -> None:
    """Render source and target side by side, the target coloured by its matched source point's position."""
    from demo2robot.matching.correspondence import Correspondence
    from demo2robot.viz.correspondence import render_correspondence

    _check_output(out, ".png")
    src, tgt = _load(source), _load(target)
    corr = Correspondence.load(map_file)
    if corr.target_to_source.shape != (tgt.n_vertices,) or corr.source_to_target.shape != (src.n_vertices,):
        raise InputError(map_file, f"map is for {len(corr.source_to_target)} / {len(corr.target_to_source)} vertices, "
                                   f"meshes have {src.n_vertices} / {tgt.n_vertices}")
    kp = None
    if keypoints:
        try:
            kp = [int(k) for k in _csv(keypoints)]
        except ValueError:
            raise InputError(None, f"--keypoints must be integers (got '{keypoints}')") from None
        if min(kp) < 0 or max(kp) >= src.n_vertices:
            raise InputError(None, f"--keypoints must lie in 0..{src.n_vertices - 1}")
    render_correspondence(src, tgt, corr.target_to_source, out, source_keypoints=kp, source_to_target=corr.source_to_target)
    typer.echo(f"picture: {out}")


@app.command("show-groups")
def show_groups(
    instance: Path = typer.Argument(..., metavar="DIR", help="an instance folder: simple_mesh.obj + groups.txt"),
    out: Path = typer.Option(..., "--out", "-o", metavar="PNG", help="picture to write (.png)"),
) -> None:
    """Show an instance's semantic groups, one colour each, from the front and the back."""
    import json as _json

    from demo2robot.datasets.densecorr3d import Instance
    from demo2robot.viz.groups import render_groups

    _check_output(out, ".png")
    if not instance.is_dir():
        raise InputError(instance, "is not an instance folder")
    inst = Instance(instance.parent.name, instance.name, instance)
    names = [f"group {g}" for g in range(len(inst.groups))]
    meta = instance.parent.parent / "categories.json"
    if meta.exists():
        listed = _json.loads(meta.read_text()).get(inst.category, {}).get("groups")
        if listed and len(listed) == len(names):
            names = listed
    render_groups(inst.simple_mesh, inst.labels, names, out, title=inst.id)
    typer.echo(f"picture: {out}")


if __name__ == "__main__":
    main()
