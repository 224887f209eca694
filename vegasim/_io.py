"""Small file helpers shared by the commands."""
from __future__ import annotations

import pathlib

import pandas as pd


def write_csv(path, df: pd.DataFrame, comment: str, index: bool = False, float_format: str = "%.8g") -> pathlib.Path:
    """Write ``df`` as CSV under a one-line ``# comment`` header (units, inputs); creates the folder."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        fh.write("# " + " ".join(comment.split()) + "\n")
        df.to_csv(fh, index=index, float_format=float_format)
    return path
