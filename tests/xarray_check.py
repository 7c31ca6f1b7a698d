"""Open a results file as a user of xarray would (issues 11 and 23), and check what makes
it usable.

``xarray.open_datatree(path, engine="h5netcdf")`` must succeed without help and without a
warning (every warning is an error here): every group aligned with its parents, every
array axis a named dimension (h5netcdf warns, and names the axis ``phony_dim_<k>``, when
a dataset has no dimension scale), CF's ``units`` and ``long_name`` (and the project's
``description``) on every variable, and the root attribute ``Conventions``.  Each group
of variables must also open alone, ``xr.open_dataset(path, group=...)``, with every one
of its dimensions a coordinate (``time`` in each group of a run's records).
"""

from __future__ import annotations

import warnings

import pytest

from studies.results import CONVENTIONS


def open_tree(path, *, root: bool = True):
    """The file at ``path`` as an ``xarray.DataTree``, loaded into memory and closed.

    ``root = False``: a file holding one writer's group only, whose root attributes are
    no writer's concern (no ``Conventions``).  Skips the test when xarray or h5netcdf
    (the optional ``xarray`` extra) is missing.
    """
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # h5netcdf's warning about unnamed axes, say
        tree = xr.open_datatree(path, engine="h5netcdf")
        tree.load()
        tree.close()
        assert not root or tree.attrs.get("Conventions") == CONVENTIONS, path
        for node in tree.subtree:
            for name, var in node.dataset.variables.items():
                where = f"{path}:{node.path.rstrip('/')}/{name}"
                assert not any(str(d).startswith("phony_dim") for d in var.dims), where
                for key in ("units", "long_name", "description"):
                    assert key in var.attrs, (where, key)
            own = node.to_dataset(inherit=False)
            if not own.data_vars:
                continue
            group = node.path if node.path != "/" else None
            with xr.open_dataset(path, engine="h5netcdf", group=group) as alone:
                where = f"{path}:{node.path}"
                assert set(alone.data_vars) == set(own.data_vars), where
                missing = [d for d in alone.dims if d not in alone.coords]
                assert not missing, (where, missing)
    return tree
