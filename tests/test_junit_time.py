"""JUnit testcase time: the wall time of the episodes the check's verdict is judged on (the
rows' wall_s summed over its configuration(s) and seeds; checks sharing a campaign each count
its episodes)."""

from xml.etree import ElementTree

import pytest

from harness.validate import junit_xml, load_suite, validate

SUITE = '''
[defaults]
sim = "analytic"
scenario = "lqr-wind"
controller = "open-loop"
metric = "final_position_error"
comparator = "<="

[[check]]
name = "on three seeds"
statistic = "median"
threshold = 100.0
seeds = 3

[[check]]
name = "on two seeds"
statistic = "max"
threshold = 100.0
seeds = 2
'''


def test_each_testcase_time_is_its_episodes_wall_time(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SUITE)
    report = validate(load_suite(path), fixed=True, workers=1)
    wall = report.rows.sort_by("seed").column("wall_s").to_pylist()
    assert len(wall) == 3 and all(w > 0 for w in wall)
    root = ElementTree.fromstring(junit_xml(report).encode())
    times = {case.get("name"): float(case.get("time")) for case in root.iter("testcase")}
    assert times["on three seeds"] == pytest.approx(sum(wall), abs=1e-3)
    assert times["on two seeds"] == pytest.approx(sum(wall[:2]), abs=1e-3)
