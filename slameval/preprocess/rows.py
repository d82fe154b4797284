"""The preprocessors of a table of runs: names (or all) x segmentation sources, and their labels as the
paper names them."""

from __future__ import annotations

from collections.abc import Sequence

from pydantic import BaseModel, Field

from scanio.errors import InputError
from slameval.preprocess.cleaning import Segmenting
from slameval.preprocess.config import PreprocessConfig, SegSource
from slameval.preprocess.registry import preprocessor_class, preprocessor_names

ALL = "all"


def preprocessor_label(config: PreprocessConfig) -> str:
    """The preprocessor of `config` as the paper names it, with its segmentation source where it segments:
    'Pure-Dynamic', 'DSLR-Seg (GT-Seg)', 'Detect & Delete (Model-Seg)'; an unknown name as it is."""
    try:
        cls = preprocessor_class(config.name)
    except InputError:
        return config.name
    title = cls.title or cls.name
    if issubclass(cls, Segmenting):
        return f"{title} ({'GT' if config.seg == 'gt' else 'Model'}-Seg)"
    return title


def preprocess_variants(
    names: Sequence[str], segs: Sequence[SegSource], base: PreprocessConfig
) -> list[PreprocessConfig]:
    """`base` with each name (or every registered one for ['all']), once per segmentation source in `segs`
    for those that segment (the paper's Model-Seg and GT-Seg rows), once for the others. InputError for
    'all' among other names."""
    if ALL in names:
        if len(names) > 1:
            raise InputError(f"--preproc {ALL} cannot be combined with other names ({' '.join(names)})")
        names = preprocessor_names()
    variants = []
    for name in dict.fromkeys(names):
        segmenting = issubclass(preprocessor_class(name), Segmenting)
        for seg in dict.fromkeys(segs) if segmenting else [base.seg]:
            variants.append(base.model_copy(update={"name": name, "seg": seg}))
    return variants


class PreprocessorRows(BaseModel):
    """The rows of a table of runs: preprocessors x segmentation sources (compare and the dynamism sweep)."""

    preprocessors: list[str] = Field(
        default_factory=lambda: [ALL],
        description=f"Preprocessor names, or [{ALL}] (every registered one; those needing labels are skipped "
        "for unlabelled sequences). pure-dynamic, the reference, is always run.",
    )
    segs: list[SegSource] = Field(
        default_factory=lambda: ["gt"],
        description="Segmentation sources for the preprocessors that segment (detect-delete, dslr-seg), one "
        "or both: gt = the labels (GT-Seg), model = the U-Net (Model-Seg); one row per source.",
    )

    def variants(self, base: PreprocessConfig) -> list[PreprocessConfig]:
        """The preprocessor configs of the rows: `base` with each name and source (preprocess_variants)."""
        return preprocess_variants(self.preprocessors, self.segs, base)
