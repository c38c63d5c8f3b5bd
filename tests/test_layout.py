import numpy as np
import pytest

from envs import ObsLayout


def test_slices_and_indices():
  layout = ObsLayout.of([("a", 3), ("b", 2), ("c", 4)])
  assert layout.size == 9
  assert layout.slice("b") == slice(3, 5)
  np.testing.assert_array_equal(layout.indices(["c", "a"]), [5, 6, 7, 8, 0, 1, 2])


def test_errors_name_the_term():
  with pytest.raises(ValueError, match="duplicate"):
    ObsLayout.of([("a", 1), ("a", 2)])
  with pytest.raises(KeyError, match="'z'"):
    ObsLayout.of([("a", 1)]).slice("z")
