"""graphnav.runtime.metrics.after_first_circuit: "after lap 1" counts from where the run starts."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from graphnav.runtime.metrics import after_first_circuit


@given(
    s0=st.floats(0.0, 50.0),
    lap=st.floats(0.5, 20.0),
    speed=st.floats(0.05, 1.0),
)
def test_one_lap_past_the_start(s0: float, lap: float, speed: float) -> None:
    t = np.arange(0.0, 3.0 * lap / speed, 0.05)
    s = s0 + speed * t
    after = after_first_circuit(s, lap)
    assert not np.any(after[s < s0 + lap])
    assert np.all(after[s >= s0 + lap])


def test_a_start_near_the_end_of_the_lap_is_not_a_circuit() -> None:
    # the Table I start: s = 5.1 m on a 6.1 m lap, 0.15 m/s; the old rule (s >= one lap)
    # called the first circuit done after 1 m (6.7 s), the new one after 6.1 m
    t = np.arange(0.0, 130.0, 0.05)
    after = after_first_circuit(5.1 + 0.15 * t, 6.1)
    assert t[np.argmax(after)] > 40.0
    assert after_first_circuit(np.zeros(0), 6.1).size == 0
