"""The one stamp check (graphnav/logs/stamps.py): backward steps, duplicates, gaps."""

import numpy as np

from graphnav.logs.stamps import GAP_FACTOR, stamp_issues


def test_clean_stream_has_no_issue() -> None:
    issues = stamp_issues(np.arange(10) * 0.01)
    assert issues.backwards.size == issues.duplicates.size == issues.gaps.size == 0
    assert issues.median_interval == np.median(np.diff(np.arange(10) * 0.01))


def test_each_issue_names_the_interval_into_the_sample() -> None:
    t_ns = np.array([0, 10, 20, 20, 30, 15, 25, 35, 200], dtype=np.int64)
    issues = stamp_issues(t_ns)
    assert issues.backwards.tolist() == [4]  # 30 -> 15: the step into sample 5
    assert issues.duplicates.tolist() == [2]  # 20 -> 20: the step into sample 3
    assert issues.median_interval == 10.0
    assert issues.gaps.tolist() == [7]  # 165 > 5 x 10
    assert issues.longest_interval == 165
    assert GAP_FACTOR == 5.0


def test_short_and_constant_streams() -> None:
    assert stamp_issues(np.array([1.0])).intervals.size == 0
    assert stamp_issues(np.array([1.0])).longest_interval == 0.0
    const = stamp_issues(np.array([2.0, 2.0, 2.0]))
    assert const.duplicates.tolist() == [0, 1] and const.gaps.size == 0
    assert const.median_interval == 0.0
