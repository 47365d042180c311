"""Training the refiner: semantic-distance loss + preservation loss, Adam, validation AUC per epoch.

Augmented variants of every training instance are drawn once before the first step (rendering,
remeshing and operators cost ~1 s a sample on a CPU, the refiner step much less), then each
epoch visits them all in category-paired batches: two samples of one category per pair, vertex
pairs drawn within each and across the two, D_semantic across meshes taken from the second
mesh's groups (the appendix's definition).

Under torchrun every rank builds a share of the pool and of the validation, and each step's pairs
are split across ranks (DistributedDataParallel sums their gradients). Every random draw is a
function of (seed, sample) or (seed, epoch, step, pair), not of the order work is done in, so N
processes follow one process's loss trajectory up to float summation order.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from demo2robot.datasets.densecorr3d import DenseCorr3D, Instance
from demo2robot.evaluation.bench import semantic_scorer
from demo2robot.evaluation.metrics import auc as auc_of
from demo2robot.evaluation.metrics import distance_to_groups
from demo2robot.features.config import FeatureConfig, RenderConfig
from demo2robot.features.extract import Extractor, FeaturesUsed, fmap_scaled
from demo2robot.features.backbones.base import make_backbone
from demo2robot.matching.fmap import entropy_samples_of
from demo2robot.matching.matcher import MatchConfig, MatchInput, match_inputs
from demo2robot.refine.checkpoint import save_checkpoint
from demo2robot.refine.diffusionnet import diffusing_channels
from demo2robot.refine.model import Refiner, RefinerConfig
from demo2robot.training.distributed import Ranks
from demo2robot.training.losses import pair_distances, preservation_loss, semantic_distance_loss
from demo2robot.training.samples import Augmentation, Sample, make_sample


log = logging.getLogger(__name__)
REDRAWS = 5  # augmentations tried per training sample before the instance is called unusable


class TrainConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    backbone: str = "colour"
    weights: str | None = Field(None, description="DINOv2 folder for dinov2 backbones")
    width: int = Field(256, ge=8)
    blocks: int = Field(4, ge=1)
    out_dim: int = Field(512, ge=2)
    hks: int = Field(16, ge=0)
    # 0, not the paper's 6: our meshes come in arbitrary poses, and with the xyz encoding the refiner
    # learned pose-specific cues (validation AUC 0.78 with 6 octaves vs 0.91 without, 4-category run)
    posenc_frequencies: int = Field(0, ge=0)
    epochs: int = Field(8, ge=1)
    variants: int = Field(2, ge=1, description="augmented samples drawn per training instance")
    batch: int = Field(8, ge=2, description="meshes per step (pairs of one category)")
    lr: float = Field(1e-3, gt=0)
    pairs: int = Field(4096, ge=16, description="vertex pairs per mesh pair and kind (within a, within b, across)")
    # 0.1 on the per-channel RMS: at 1 the reconstruction dominated and the semantic loss rose
    preservation: float = Field(0.1, ge=0, description="weight of the preservation loss (0: the ablation)")
    seed: int = 0
    vertices_min: int = Field(500, ge=100)
    vertices_max: int = Field(2500, ge=100)
    slice_probability: float = Field(0.5, ge=0, le=1)
    rotate: bool = True
    render: RenderConfig = RenderConfig()

    def refiner_config(self, feature_dim: int) -> RefinerConfig:
        return RefinerConfig(backbone=self.backbone, feature_dim=feature_dim, hks=self.hks,
                             posenc_frequencies=self.posenc_frequencies, width=self.width, blocks=self.blocks,
                             out_dim=self.out_dim)


@dataclass
class EpochLog:
    epoch: int
    semantic: float
    preservation: float
    val_auc: float
    seconds: float
    diffusing: list[int] = field(default_factory=list)  # channels per block with a time above 0


@dataclass
class TrainResult:
    model: Refiner
    epochs: list[EpochLog] = field(default_factory=list)
    best_epoch: int = 0
    step_losses: list[float] = field(default_factory=list)  # the batch loss of every step, all ranks together
    world: int = 1


Report = Callable[[str, int, int], None]  # (what, done, total)


def lifting_extractor(config: TrainConfig) -> Extractor:
    backbone = make_backbone(config.backbone, config.weights)
    fc = FeatureConfig(kind="colour", render=config.render)  # kind only labels the lifting config here
    return Extractor(fc, FeaturesUsed(kind=config.backbone, backbone=backbone.name), backbone)


def build_pool(instances: list[Instance], config: TrainConfig, extractor: Extractor, report: Report | None,
               ranks: Ranks = Ranks()) -> list[Sample]:
    aug = Augmentation(config.rotate, config.slice_probability, (config.vertices_min, config.vertices_max))
    total = len(instances) * config.variants
    done = 0

    def one(k: int) -> Sample:
        nonlocal done
        inst = instances[k // config.variants]
        if report:
            report(f"augmenting {inst.id}", done * ranks.world, total)
        done += 1
        # a generator per sample, so that which rank draws it changes nothing
        for attempt in range(REDRAWS):
            try:
                return make_sample(inst, extractor, np.random.default_rng([config.seed, k, attempt]), aug)
            except RuntimeError as exc:  # a slice the remesher cannot bring under budget: draw again
                log.info("training sample %d (%s): %s; drawing another augmentation", k, inst.id, exc)
        raise ValueError(f"{inst.id}: no augmentation of it could be remeshed in {REDRAWS} draws")

    return ranks.gather(total, one)


def standardise(model: Refiner, pool: list[Sample]) -> None:
    x = np.concatenate([s.inputs[s.seen] for s in pool])
    model.input_mean.copy_(torch.from_numpy(x.mean(0)))
    model.input_std.copy_(torch.from_numpy(np.maximum(x.std(0), 1e-3)))


def pair_generator(seed: int, epoch: int, step: int, pair: int) -> torch.Generator:
    """The vertex-pair draws of one mesh pair in one step, whichever rank computes it."""
    state = np.random.SeedSequence([seed, epoch, step, pair]).generate_state(1, np.uint64)[0]
    return torch.Generator().manual_seed(int(state >> np.uint64(1)))


def pair_loss(model: Refiner, a: Sample, b: Sample, config: TrainConfig, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    device = model.input_mean.device
    fa = model(torch.from_numpy(a.inputs).to(device), a.ops)
    fb = model(torch.from_numpy(b.inputs).to(device), b.ops)
    la, lb = torch.from_numpy(a.labels), torch.from_numpy(b.labels)
    va, vb = torch.nonzero(la >= 0)[:, 0], torch.nonzero(lb >= 0)[:, 0]
    P = config.pairs

    def draw(valid):
        return valid[torch.randint(len(valid), (P,), generator=gen)]

    i1, j1, i2, j2, i3, j3 = draw(va), draw(va), draw(vb), draw(vb), draw(va), draw(vb)
    Da, Db = torch.from_numpy(a.group_distances).float(), torch.from_numpy(b.group_distances).float()
    sem = torch.cat([Da[la[i1], la[j1]], Db[lb[i2], lb[j2]], Db[la[i3], lb[j3]]])
    ok = torch.isfinite(sem)
    i1, j1, i2, j2, i3, j3 = (t.to(device) for t in (i1, j1, i2, j2, i3, j3))
    feat = torch.cat([pair_distances(fa, fa, i1, j1), pair_distances(fb, fb, i2, j2), pair_distances(fa, fb, i3, j3)])
    semantic = semantic_distance_loss(feat[ok.to(device)], sem[ok].to(device))
    C = model.config.feature_dim
    pres = torch.zeros((), device=device)
    if config.preservation > 0:
        for s, f in ((a, fa), (b, fb)):
            target = (torch.from_numpy(s.lifted).to(device) - model.input_mean[:C]) / model.input_std[:C]
            pres = pres + 0.5 * preservation_loss(target, model.back_projection(f), torch.from_numpy(s.seen).to(device))
    return semantic, pres


class StepLoss(torch.nn.Module):
    """One rank's part of a step's loss, as one forward pass (what DistributedDataParallel wraps).

    A rank's pairs are scaled by world / len(group): DDP averages the ranks' gradients, so the sum
    is the single-process gradient of the batch mean. A rank with no pair in a short batch runs
    one pair at weight 0, because every rank must take part in each gradient reduction."""

    def __init__(self, model: Refiner, config: TrainConfig):
        super().__init__()
        self.model = model
        self.config = config

    def forward(self, pairs: list[tuple[Sample, Sample, torch.Generator]], scale: float):
        loss = torch.zeros((), device=self.model.input_mean.device)
        sem_sum = pres_sum = 0.0
        for a, b, gen in pairs:
            sem, pres = pair_loss(self.model, a, b, self.config, gen)
            loss = loss + scale * (sem + self.config.preservation * pres)
            sem_sum, pres_sum = sem_sum + sem.item(), pres_sum + pres.item()
        return loss, sem_sum, pres_sum


def batches(pool: list[Sample], batch: int, rng: np.random.Generator) -> list[list[tuple[int, int]]]:
    """One epoch: every sample once as the first of a same-category pair, in shuffled batches."""
    by_cat: dict[str, list[int]] = {}
    for i, s in enumerate(pool):
        by_cat.setdefault(s.category, []).append(i)
    pairs = []
    for i in rng.permutation(len(pool)):
        mates = [j for j in by_cat[pool[i].category] if pool[j].instance != pool[i].instance] or by_cat[pool[i].category]
        pairs.append((int(i), int(rng.choice(mates))))
    per = max(1, batch // 2)
    return [pairs[k:k + per] for k in range(0, len(pairs), per)]


class Validator:
    """Validation AUC with the bench's own scoring: ordered pairs of distinct val instances within each
    category (a self-pair scores near 1 and only shrinks the differences the choice is made on)."""

    def __init__(self, instances: list[Instance], extractor: Extractor, model_config: RefinerConfig,
                 ranks: Ranks = Ranks()):
        self.ranks = ranks
        self.samples = ranks.gather(len(instances), lambda k: make_sample(instances[k], extractor, None).with_inputs(model_config))
        self.instances = instances
        self.dists = {i.id: distance_to_groups(i.simple_mesh.vertices, i.simple_mesh.faces, i.groups) for i in instances}
        # features are supplied, not computed; k = 10 without ZoomOut: cheaper, and it is the
        # criterion the shipped checkpoint's best epoch was chosen by
        # no geometric check: the criterion predates it, and it would swap HKS/WKS maps into the refiner's score
        self.config = MatchConfig(vertices=None, features="geometric", zoomout=None, geometric_check=False)
        by_cat: dict[str, list[int]] = {}
        for k, inst in enumerate(instances):
            by_cat.setdefault(inst.category, []).append(k)
        self.pairs = [(a, b) for members in by_cat.values() for a in members for b in members if a != b]

    def __call__(self, model: Refiner) -> float:
        if not self.pairs:
            return float("nan")
        features = {}

        def input_of(k: int) -> MatchInput:
            if k not in features:  # only the samples this rank's pairs need
                s = self.samples[k]
                # the per-channel scale, not match's per-vertex default: with it the AUC of a tiny model
                # followed float noise (two gloo processes: 0.448 vs 0.290 at equal losses to 1e-6)
                f = fmap_scaled(model.features(s.inputs, s.ops), s.basis.mass)
                features[k] = MatchInput(s.prepared, s.basis, f, entropy_samples_of(s.vertices, self.config.fmap),
                                         FeaturesUsed(kind="validation"))
            return features[k]

        def score(p: int) -> float:
            a, b = self.pairs[p]
            t2s = match_inputs(input_of(a), input_of(b), self.config).target_to_source
            ia, ib = self.instances[a], self.instances[b]
            return auc_of(semantic_scorer(ia, ib, self.dists[ia.id])(t2s))

        curves = self.ranks.gather(len(self.pairs), score)
        by_cat: dict[str, list[float]] = {}
        for (a, _), c in zip(self.pairs, curves):
            by_cat.setdefault(self.instances[a].category, []).append(c)
        return float(np.mean([np.mean(v) for v in by_cat.values()]))


def train(dataset: DenseCorr3D, config: TrainConfig, report: Report | None = None,
          epoch_done: Callable[[EpochLog], None] | None = None, ranks: Ranks = Ranks()) -> TrainResult:
    """Train on the dataset's train split, choosing the epoch by validation AUC. Every rank of a
    torchrun job calls this with its own `ranks`; all return the same model."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed + 1)
    train_set = dataset.split("train")
    if not train_set:
        raise ValueError(f"{dataset.root} has no training instances (train_files.txt)")
    if config.batch // 2 < ranks.world and ranks.main:
        log.warning("--batch %d is %d mesh pairs a step for %d processes: %d of them idle each step; "
                    "--batch %d gives every process a pair", config.batch, config.batch // 2, ranks.world,
                    ranks.world - config.batch // 2, 2 * ranks.world)
    extractor = lifting_extractor(config)
    model = Refiner(config.refiner_config(extractor.backbone.dim))
    pool = [s.with_inputs(model.config) for s in build_pool(train_set, config, extractor, report, ranks)]
    standardise(model, pool)
    validator = Validator(dataset.split("val"), extractor, model.config, ranks)
    model.to(ranks.device)
    pool = [s.on(ranks.device) for s in pool]
    step_loss = StepLoss(model, config)
    if ranks.distributed:
        from torch.nn.parallel import DistributedDataParallel

        # the back-projection takes no part without the preservation loss
        step_loss = DistributedDataParallel(step_loss, device_ids=[ranks.device.index] if ranks.device.type == "cuda" else None,
                                            find_unused_parameters=config.preservation == 0)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    result = TrainResult(model, world=ranks.world)
    best, best_state = -np.inf, None
    for epoch in range(1, config.epochs + 1):
        t0 = time.perf_counter()
        model.train()
        sem_sum, pres_sum, n = 0.0, 0.0, 0
        plan = batches(pool, config.batch, rng)
        for step, group in enumerate(plan):
            opt.zero_grad()
            mine = [(pool[i], pool[j], pair_generator(config.seed, epoch, step, k))
                    for k, (i, j) in enumerate(group) if k % ranks.world == ranks.rank]
            scale = ranks.world / len(group)
            if not mine:
                i, j = group[0]
                mine, scale = [(pool[i], pool[j], pair_generator(config.seed, epoch, step, 0))], 0.0
            loss, sem, pres = step_loss(mine, scale)
            loss.backward()
            opt.step()
            sem, pres = ranks.total(sem if scale else 0.0, pres if scale else 0.0)
            sem_sum, pres_sum, n = sem_sum + sem, pres_sum + pres, n + len(group)
            result.step_losses.append((sem + config.preservation * pres) / len(group))
            if report:
                report(f"epoch {epoch}/{config.epochs} semantic {sem_sum / n:.3f} preservation {pres_sum / n:.3f}",
                       step + 1, len(plan))
        val = validator(model)
        log = EpochLog(epoch, sem_sum / n, pres_sum / n, val, time.perf_counter() - t0, diffusing_channels(model))
        result.epochs.append(log)
        if epoch_done:
            epoch_done(log)
        if not np.isfinite(val) or val > best:
            best, result.best_epoch = (val if np.isfinite(val) else best), epoch
            best_state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    model.to("cpu")
    if best_state is not None:
        model.load_state_dict(best_state)
    return result


def describe(dataset: DenseCorr3D, config: TrainConfig) -> str:
    """What the checkpoint was trained on, hashed into it: the data's identity and the recipe."""
    ids = ",".join(sorted(i.id for i in dataset.split("train")))
    return f"data={dataset.root.name} train=[{ids}] config={config.model_dump_json()}"


def save(result: TrainResult, path, dataset: DenseCorr3D, config: TrainConfig) -> None:
    training = {"epochs": [vars(e) for e in result.epochs], "best_epoch": result.best_epoch,
                "config": config.model_dump(), "processes": result.world, "step_losses": result.step_losses}
    save_checkpoint(result.model, path, describe(dataset, config), training)
