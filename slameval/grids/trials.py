"""Trial planning: which runs a grid makes. A trial is one run (slameval.evaluate) of one preprocessor on
one sequence; with traffic seeds, the trials of a sequence are the same drive through other moving traffic
(its SimTown variants, slameval.data.simtown.traffic_variant). The reference, Pure-Dynamic, is always
planned first."""

from __future__ import annotations

from collections.abc import Sequence

from pydantic import BaseModel, Field

from scanio.kitti import normalize_sequence_id
from scanio.progress import Progress
from simtown.catalogue import traffic_variant
from simtown.dynamism import Dynamism, sequence_dynamism
from slameval.grids.cells import REFERENCE
from slameval.preprocess import (
    PreprocessConfig,
    make_preprocessor,
    preprocessor_class,
    preprocessor_label,
)
from slameval.single_run.config import RunConfig, absolute_paths
from slameval.single_run.inputs import open_run_sequence, run_frames


def trial_sequences(seq: str, seeds: Sequence[int] | None) -> list[tuple[int | None, str]]:
    """(traffic seed, sequence id) of each trial of `seq`: `seq` itself without seeds; else seq's drive,
    scenario and density through the traffic of each seed (a seed in `seq` itself is replaced). Seeds that
    give the same sequence (all of them at density none) are one trial, the first one's: the same scans
    again are not another sample of the traffic."""
    if seeds is None:
        return [(None, seq)]
    first_seed: dict[str, int] = {}
    for k in seeds:
        first_seed.setdefault(traffic_variant(seq, k), k)
    return [(k, sid) for sid, k in first_seed.items()]


def table_sequence(seq: str, seeds: Sequence[int] | None) -> str:
    """The id a sequence's cells carry: `seq`, or with seeds the seed-0 id of its traffic variants."""
    return normalize_sequence_id(seq if seeds is None else traffic_variant(seq, 0))


def with_reference(preprocessors: Sequence[PreprocessConfig]) -> list[PreprocessConfig]:
    """The preprocessors with the reference (REFERENCE) first; added when missing."""
    reference = [p for p in preprocessors if p.name == REFERENCE][:1]
    if not reference:
        reference = [PreprocessConfig(name=REFERENCE)]
    return [*reference, *(p for p in preprocessors if p.name != REFERENCE)]


def with_backend(base: RunConfig, backend: str | None) -> RunConfig:
    """`base` with its odometry backend set to `backend` (None: as it is)."""
    if backend is None or backend == base.slam.odometry.backend:
        return base
    slam = base.slam.model_copy(
        update={"odometry": base.slam.odometry.model_copy(update={"backend": backend})}
    )
    return base.model_copy(update={"slam": slam})


class Trial(BaseModel):
    """One run of a comparison grid as planned: its config (absolute paths), its sequence and preprocessor,
    and the sequence's dynamism."""

    config: RunConfig
    sequence: str = Field(description="the id of the sequence opened (a traffic variant: 05-t3)")
    traffic_seed: int | None
    backend: str = Field("kiss-icp", description="its odometry backend")
    preprocessor: int = Field(description="the index of its preprocessor, the reference 0")
    label: str
    dynamism: Dynamism | None
    frames: int = Field(description="the frames it runs")
    cost: float = Field(
        description="expected time: frames x the preprocessor's relative cost (Preprocessor.relative_cost)"
    )


def plan_trials(
    seq: str,
    preprocessors: Sequence[PreprocessConfig],
    base: RunConfig,
    seeds: Sequence[int] | None = None,
    progress: Progress | None = None,
    skip_unlabelled: bool = False,
) -> tuple[list[Trial], list[str]]:
    """Every trial of `seq` (trial_sequences) through the reference and `preprocessors`, and the notes
    'SEQ PREPROCESSOR: why' of those left out. Opens each trial's sequence (generating a missing built-in
    one, reported to `progress`): the runs then only read it.

    `base` gives everything but the sequence and the preprocessor config. With `skip_unlabelled`,
    preprocessors that need labels are left out for sequences without labels instead of failing."""
    trials: list[Trial] = []
    skipped: list[str] = []
    for seed, sid in trial_sequences(seq, seeds):
        sequence = open_run_sequence(base.model_copy(update={"seq": sid}), progress)
        shares = sequence_dynamism(sequence)
        frames = run_frames(base, sequence)
        for index, preprocess in enumerate(with_reference(preprocessors)):
            if skip_unlabelled and make_preprocessor(preprocess).needs_labels and not sequence.has_labels:
                skipped.append(f"{sequence.seq} {preprocess.name}: the sequence has no labels")
                continue
            config = absolute_paths(base.model_copy(update={"seq": sid, "preprocess": preprocess}))
            trials.append(
                Trial(
                    config=config,
                    sequence=sequence.seq,
                    traffic_seed=seed,
                    backend=base.slam.odometry.backend,
                    preprocessor=index,
                    label=preprocessor_label(preprocess),
                    dynamism=shares,
                    frames=frames,
                    cost=frames * preprocessor_class(preprocess.name).relative_cost(preprocess),
                )
            )
    return trials, skipped
