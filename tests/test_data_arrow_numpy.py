"""Arrow columns to NumPy without pyarrow's pandas-backed conversion (modelgen.data.read._to_numpy)."""

import numpy as np
import pyarrow as pa

from modelgen.data.read import _to_numpy


def test_fixed_width_numbers_are_read_from_the_buffer_at_their_offset():
    for typ, values in [(pa.float64(), [0.5, -1.25, 3.0, 7.75, 1e300]), (pa.int64(), [1, 2, 3, 2**62, -5]),
                        (pa.int32(), [1, -2, 3, 4, 5]), (pa.float32(), [0.5, 1.5, 2.5, 3.5, 4.5])]:
        arr = pa.array(values, type=typ)
        np.testing.assert_array_equal(_to_numpy(arr), np.asarray(values, dtype=_to_numpy(arr).dtype))
        part = arr.slice(2, 2)                     # a view with a non-zero offset into the buffer
        np.testing.assert_array_equal(_to_numpy(part), np.asarray(values[2:4], dtype=_to_numpy(arr).dtype))
        assert _to_numpy(arr.slice(5, 0)).size == 0


def test_nulls_and_other_types_take_the_pyarrow_conversion():
    out = _to_numpy(pa.array([1.0, None, 3.0]))
    assert np.isnan(out[1]) and out[0] == 1.0 and out[2] == 3.0
    np.testing.assert_array_equal(_to_numpy(pa.array([True, False])), [True, False])
