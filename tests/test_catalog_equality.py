"""Module types compare by their fields, whatever derived values they have cached.

A catalog sent to a Dask worker comes back as other objects; comparing one of its
types with the built-in one raised numpy's "truth value of an array is ambiguous"
once either had computed its cached arrays (axis limits, efforts): pydantic's
``__eq__`` compares ``__dict__`` first, which holds them.
"""

from __future__ import annotations

import pickle

from designer.model import builtin_catalog


def test_a_copied_type_equals_its_original_after_derived_arrays_were_cached():
    cat = builtin_catalog()
    a = cat["robmat"]
    a.axis_limits, a.axis_efforts  # cached on the instance
    b = pickle.loads(pickle.dumps(a))
    b.axis_efforts
    assert a == b and not (a != b)
    assert a != cat["tool"]
    assert (a == "robmat") is False
