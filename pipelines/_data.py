"""Loading a generated dataset for the train/evaluate commands (one line errors)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from simulate.dataset import read_dataset

from .cli import UserError


def load_dataset(directory: Path) -> tuple[pd.DataFrame, dict]:
    """The recording table and manifest of a dataset directory written by pipelines.generate."""
    try:
        return read_dataset(directory)
    except ValueError as exc:
        raise UserError(str(exc)) from None
