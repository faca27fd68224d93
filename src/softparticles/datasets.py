"""Several study datasets as one DataFrame, keeping what each one's ``attrs`` say.

``softparticles.load(DIR)`` returns a DataFrame whose ``attrs`` carry the units, the spec and
the path of the study; the plots read them (log axes of ``log`` ranges, refined lattices, the
title). ``pandas.concat`` drops ``attrs`` as soon as they differ, so :func:`combine` merges
them itself. Nothing here reads files.
"""

from __future__ import annotations

import pandas as pd

__all__ = ["combine", "specs_of"]


def combine(frames) -> pd.DataFrame:
    """Concatenate the results of several studies (``softparticles.load`` frames) into one.

    Parameters
    ----------
    frames : sequence of pandas.DataFrame
        Results of studies of the same dimension, each with the ``attrs`` of
        :func:`softparticles.load` (possibly filtered with ``df.query``).

    Returns
    -------
    pandas.DataFrame
        The rows of all frames in the order given (``case_id`` is per study, so it may repeat),
        with the union of their columns. Label columns (``regime``, ``status``, ``flow``) stay
        Categoricals, with the union of the categories. ``attrs``:

        * ``units``, ``descriptions``: per column, merged;
        * ``specs``, ``spec_hashes``, ``paths``: one entry per frame;
        * ``spec``: the common spec if all frames come from the same study, else None;
        * ``n_cases``: the sum of the frames' ``n_cases``.

        A single frame is returned as a copy with these ``attrs`` added.

    Raises
    ------
    ValueError
        No frames, a frame without the ``attrs`` of a study, or studies of different ``dim``.
    """
    frames = list(frames)
    if not frames:
        raise ValueError("frames: expected at least one DataFrame")
    for index, frame in enumerate(frames):
        if not isinstance(frame, pd.DataFrame):
            raise ValueError(f"frames[{index}]: expected a DataFrame, got "
                             f"{type(frame).__name__}")
        if not specs_of(frame):
            raise ValueError(f"frames[{index}]: no study spec in its attrs (read the results "
                             "with softparticles.load)")
    specs = [spec for frame in frames for spec in specs_of(frame)]
    dims = sorted({spec["study"]["dim"] for spec in specs})
    if len(dims) > 1:
        raise ValueError("frames: cannot combine 2-D and 3-D studies (their columns differ in "
                         "meaning, e.g. aspect_c)")
    combined = pd.concat([_plain(frame) for frame in frames], ignore_index=True)
    for column in combined.columns:
        parts = [frame[column] for frame in frames if column in frame.columns]
        if all(isinstance(part.dtype, pd.CategoricalDtype) for part in parts):
            combined[column] = _union_categorical(parts, combined[column])
    units, descriptions = {}, {}
    for frame in frames:
        units.update(frame.attrs.get("units", {}))
        descriptions.update(frame.attrs.get("descriptions", {}))
    hashes = [h for frame in frames for h in _listed(frame.attrs, "spec_hashes", "spec_hash")]
    combined.attrs = {
        "units": units, "descriptions": descriptions, "specs": specs, "spec_hashes": hashes,
        "paths": [p for frame in frames for p in _listed(frame.attrs, "paths", "path")],
        "spec": specs[0] if len(set(hashes)) == 1 and None not in hashes else None,
        "n_cases": sum(int(frame.attrs.get("n_cases", len(frame))) for frame in frames),
    }
    return combined


def specs_of(df: pd.DataFrame) -> list[dict]:
    """The specs behind a results frame: ``attrs["specs"]`` if combined, else ``[spec]``."""
    attrs = df.attrs
    if attrs.get("specs"):
        return list(attrs["specs"])
    return [attrs["spec"]] if attrs.get("spec") else []


def _plain(frame: pd.DataFrame) -> pd.DataFrame:
    out = frame.copy(deep=False)
    out.attrs = {}
    return out


def _listed(attrs: dict, many: str, one: str) -> list:
    return list(attrs[many]) if many in attrs else [attrs.get(one)]


def _union_categorical(parts, combined: pd.Series) -> pd.Series:
    """One Categorical over the union of the parts' categories (order of first appearance)."""
    categories = []
    for part in parts:
        categories.extend(c for c in part.cat.categories if c not in categories)
    ordered = all(part.cat.ordered for part in parts) and all(
        list(part.cat.categories) == categories for part in parts)
    return pd.Categorical(combined.astype(object), categories=categories, ordered=ordered)
