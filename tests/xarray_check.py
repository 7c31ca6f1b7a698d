"""Open a results file as a user of xarray would (issue 11), and check what makes it usable.

``xarray.open_datatree(path, engine="h5netcdf")`` must succeed without help: every group
aligned with its parents, every array axis a named dimension (h5netcdf warns, and names
the axis ``phony_dim_<k>``, when a dataset has no dimension scale), and ``units`` and
``description`` on every variable.
"""

from __future__ import annotations

import warnings

import pytest


def open_tree(path):
    """The file at ``path`` as an ``xarray.DataTree``, loaded into memory and closed.

    Skips the test when xarray or h5netcdf (the optional ``xarray`` extra) is missing.
    """
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # h5netcdf's warning about unnamed axes, say
        tree = xr.open_datatree(path, engine="h5netcdf")
        tree.load()
    tree.close()
    for node in tree.subtree:
        for name, var in node.dataset.variables.items():
            where = f"{path}:{node.path.rstrip('/')}/{name}"
            assert not any(str(d).startswith("phony_dim") for d in var.dims), where
            assert "units" in var.attrs and "description" in var.attrs, where
    return tree
