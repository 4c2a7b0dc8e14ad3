"""The leaderboard of ``eventkit dataset eval --detector A --detector B``: detectors side by
side on one suite.

:func:`leaderboard` turns one metrics table per detector (rows of
:func:`pipelines.metrics.recording_metrics`, one per recording) into two tables: one row per
detector with its medians over the suite, and the honest good rate of every scene under
every detector. :func:`to_markdown` prints a table as Markdown (for a paper or a README).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

SUMMARY = {
    "pole_good_rate": "good (median)",
    "pole_good_near_rate": "good near",
    "pole_good_far_rate": "good far",
    "depth_robust_rel_err_median": "depth error (median)",
}
"""The columns averaged over the suite (medians over its recordings), and their titles."""


def _scene(row: pd.Series) -> str:
    name = str(row.get("file", ""))
    return name.rsplit("/", 1)[-1].removesuffix(".h5")


def leaderboard(tables: Mapping[str, pd.DataFrame]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(summary, per_scene)`` of ``{detector: metrics table}``.

    ``summary`` has one row per detector: recordings scored, failed tasks, the median of
    each :data:`SUMMARY` column over the recordings and, where the recordings say, how many
    reached the target. ``per_scene`` holds each recording's ``pole_good_rate`` by
    detector, and a last row with the medians.

    Examples
    --------
    >>> a = pd.DataFrame({"file": ["s/r0.h5", "s/r1.h5"], "status": ["ok", "ok"],
    ...                   "pole_good_rate": [0.9, 0.7], "pole_good_near_rate": [1.0, 0.8],
    ...                   "pole_good_far_rate": [0.8, 0.6],
    ...                   "depth_robust_rel_err_median": [0.02, 0.04],
    ...                   "reached": [True, False]})
    >>> summary, scenes = leaderboard({"snn": a})
    >>> summary.iloc[0].to_dict()["good (median)"], summary.iloc[0].to_dict()["reached"]
    (0.8, '1/2')
    >>> scenes.index.tolist()
    ['r0', 'r1', 'median']
    """
    rows, scenes = [], {}
    for name, table in tables.items():
        ok = table[table["status"] == "ok"] if "status" in table else table
        row = {"detector": name, "recordings": len(ok), "failed": len(table) - len(ok)}
        for column, title in SUMMARY.items():
            values = pd.to_numeric(ok.get(column, pd.Series(dtype=float)), errors="coerce")
            row[title] = float(np.nanmedian(values)) if values.notna().any() else np.nan
        if "reached" in ok and len(ok):
            row["reached"] = f"{int(ok['reached'].astype(bool).sum())}/{len(ok)}"
        rows.append(row)
        scenes[name] = pd.Series(ok["pole_good_rate"].to_numpy(dtype=float),
                                 index=[_scene(r) for _, r in ok.iterrows()])
    per_scene = pd.DataFrame(scenes).sort_index()
    per_scene.loc["median"] = per_scene.median(numeric_only=True)
    return pd.DataFrame(rows), per_scene


def _cell(value) -> str:
    if isinstance(value, float | np.floating):
        return "—" if np.isnan(value) else f"{value:.3f}"
    return str(value)


def to_markdown(table: pd.DataFrame, *, index: bool = False) -> str:
    """``table`` as a Markdown table (numbers to 3 decimals, NaN as —).

    Examples
    --------
    >>> print(to_markdown(pd.DataFrame({"detector": ["snn"], "good": [0.91234]})))
    | detector | good |
    | --- | ---: |
    | snn | 0.912 |
    """
    frame = table.reset_index() if index else table
    heads = [str(c) for c in frame.columns]
    numeric = [pd.api.types.is_numeric_dtype(frame[c]) for c in frame.columns]
    lines = ["| " + " | ".join(heads) + " |",
             "| " + " | ".join("---:" if n else "---" for n in numeric) + " |"]
    for _, row in frame.iterrows():
        lines.append("| " + " | ".join(_cell(v) for v in row.tolist()) + " |")
    return "\n".join(lines)


def render(tables: Mapping[str, pd.DataFrame], *, markdown: bool = False) -> str:
    """The leaderboard of ``tables`` as text: the detectors' summary, then each scene's
    good rate by detector (Markdown with ``markdown``)."""
    summary, scenes = leaderboard(tables)
    parts = []
    for title, frame, index in (("detectors", summary, False),
                                ("good rate by scene", scenes, True)):
        parts.append(f"## {title}\n" if markdown else f"{title}:")
        parts.append((to_markdown(frame, index=index) if markdown
                      else frame.to_string(index=index)) + "\n")
    return "\n".join(parts)
