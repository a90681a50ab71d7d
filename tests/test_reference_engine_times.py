"""Frame times of the reference adapter never pass the run's end time (a frame past it would never be written)."""
import numpy as np

from granseg.cases import load_case
from granseg.engines.reference import output_times


def test_output_times_end_exactly_at_duration():
    for name in ("test-I", "test-II"):
        case = load_case(name)
        for td in np.linspace(0.1, 40.0, 2001):
            d, iv = td * case.time_scale, 0.25 * case.time_scale
            t = output_times(d, iv)
            assert t[0] == 0.0 and t[-1] == d
            assert np.all(np.diff(t) > 0)
            assert np.allclose(np.diff(t)[:-1], iv)
