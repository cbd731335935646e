"""The data layer: Edinburgh Forum tracks -> clean trajectories in metres.

Public API::

    from crowdnav_mif.data import load_dataset, load_forum, project_split, split_tracks
    ds = load_dataset()                 # real days from $CROWDNAV_MIF_DATA, cached
    split = project_split(ds.labelled())   # the env's time blocks: one split for all

The synthetic crowd (:mod:`crowdnav_mif.data.synthetic`) is imported lazily by
:func:`load_forum` when no data directory is configured.
"""

from __future__ import annotations

from crowdnav_mif.data.pipeline import (
    default_pipeline_config,
    find_day_files,
    load_dataset,
    load_forum,
    process_day,
)
from crowdnav_mif.data.splits import project_split, split_tracks
from crowdnav_mif.data.types import DT, DataFormatError, Dataset, DayReport, Split, Track

__all__ = [
    "DT",
    "DataFormatError",
    "Dataset",
    "DayReport",
    "Split",
    "Track",
    "default_pipeline_config",
    "find_day_files",
    "load_dataset",
    "load_forum",
    "process_day",
    "project_split",
    "split_tracks",
]
