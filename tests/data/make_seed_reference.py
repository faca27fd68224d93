"""Write the reference data of the engine before viscous and Gent particles (issue 21).

Run with the sources of a checkout of main at d056d4c (the engine without the change)::

    git worktree add --detach /tmp/mat-base d056d4c
    PYTHONPATH=/tmp/mat-base/src .venv/bin/python tests/data/make_seed_reference.py tests/data

It writes ``seed_trajectories.npz``: for each call of :data:`TRAJECTORIES`, the numeric
columns of ``simulate``'s DataFrame (``k/<column>``) and its step counts (``k/attrs``:
n_steps, n_rejected, n_rhs). ``tests/test_materials.py`` asks today's engine, with the seed's
particle given implicitly, as ``viscosity_ratio=0`` and as Gent with ``Jm=inf``, for the same
numbers bit for bit. (``schema1_demo/``, the dataset of schema version 1, was written by the
same checkout with ``softparticles run``.)
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

#: The compared trajectories: 2-D and 3-D, shear and extension, each stepper, a prestress.
TRAJECTORIES = (
    dict(G=0.3, dim=2, t_end=30.0, n_out=31),
    dict(G=0.05, dim=2, axes=(2.0, 1.0), t_end=40.0, n_out=41, method="dopri5"),
    dict(G=0.002, dim=2, axes=(1.5, 1.0), t_end=20.0, n_out=21),
    dict(G=0.4, dim=2, flow="planar_extension", t_end=10.0, n_out=11, method="dop853"),
    dict(G=0.4, dim=3, t_end=30.0, n_out=31),
    dict(G=0.1, dim=3, axes=(2.0, 1.0, 0.5), orientation_deg=(30.0, 10.0, 0.0), t_end=40.0,
         n_out=41),
    dict(G=0.2, dim=3, axes=(3.0, 1.0, 1.0), t_end=40.0, n_out=41, method="rodas4"),
    dict(G=0.2, dim=3, flow="uniaxial_extension", t_end=20.0, n_out=21),
    dict(G=0.5, dim=3, tau0=[[0.2, 0.05, 0.0], [0.05, -0.1, 0.0], [0.0, 0.0, -0.1]],
         t_end=20.0, n_out=21),
)
ATTRS = ("n_steps", "n_rejected", "n_rhs")


def main(out: Path) -> None:
    from softparticles import simulate

    arrays = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k, kwargs in enumerate(TRAJECTORIES):
            df = simulate(**kwargs)
            for column in df.columns:
                if np.issubdtype(df[column].dtype, np.number):
                    arrays[f"{k}/{column}"] = df[column].to_numpy()
            arrays[f"{k}/attrs"] = np.array([df.attrs[name] for name in ATTRS], dtype=np.int64)
            print(f"{k}: {kwargs} {len(df)} rows, {df.attrs['status']}", flush=True)
    np.savez_compressed(out / "seed_trajectories.npz", **arrays)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
