"""validate's inputs: malformed suites (types, sizes, fields a check ignores) are one line
naming the file, the check and the field, exit 2, before any episode; its two reports may not
be one file; and its JUnit XML parses whatever the messages held."""

from xml.etree import ElementTree

import pytest

from harness import validate
from harness.campaign import schedule
from harness.cli import main
from harness.validate import FAIL, INCONCLUSIVE, Check

CHECK = '''
[[check]]
name = "lands"
scenario = "lqr-wind"
sim = "analytic"
metric = "final_position_error"
statistic = "median"
comparator = "<="
threshold = 2.0
seeds = 4
'''


@pytest.fixture(autouse=True)
def no_episode(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(schedule, "run_chunk", lambda *a: pytest.fail("an episode ran"))


@pytest.mark.parametrize("text, named", [
    ("check = [1, 2]\n", "check #1: expected a [[check]] table, got 1"),
    (CHECK.replace("seeds = 4", "seeds = 4\nradius = [1]"), "field 'radius': only statistic "
                                                             "'rate'"),
    (CHECK.replace('statistic = "median"', 'statistic = "rate"') + 'radius = "x"',
     "field 'radius': statistic 'rate' needs a radius in m > 0, got 'x'"),
    (CHECK.replace("threshold = 2.0", "threshold = " + "9" * 400),
     "field 'threshold': expected a finite number, got 99999999999999999999...(400 characters)"),
    (CHECK.replace("seeds = 4", "seeds = " + "1" + "0" * 30), "field 'seeds'"),
    ("[defaults]\nfirst_seed = 9223372036854775805\n" + CHECK, "field 'first_seed'"),
    (CHECK + 'controller = ""\n', "field 'controller': expected a controller name"),
    (CHECK + 'against = "mpc"\n', "field 'against': only statistic 'paired'"),
    (CHECK.replace('name = "lands"', "name = 3"), "field 'name': expected a string, got 3"),
    (CHECK.replace('metric = "final_position_error"', "metric = ['a']"), "field 'metric'"),
])
def test_a_malformed_suite_is_one_line_and_exit_2(text, named, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and named in err, err
    assert len(err) < 700, err


def test_the_junit_and_json_reports_may_not_be_one_file(tmp_path, capsys):
    path = tmp_path / "ok.toml"
    path.write_text(CHECK)
    assert main(["validate", str(path), "--junit", "r.out", "--json", "./r.out"]) == 2
    err = capsys.readouterr().err
    assert "--junit and --json name the same file" in err and err.count("\n") == 1
    assert not (tmp_path / "r.out").exists()


def test_junit_parses_with_control_characters_and_ansi_codes_in_messages():
    nasty = "raised \x1b[31mValueError\x1b[0m: bad\x00byte\x07 \x0b\ufffe end"
    check = Check(name="a \x1b[1mbold\x1b[0m check\x01", scenario="lqr-wind",
                  metric="final_position_error", statistic="median", comparator="<=",
                  threshold=1.0, seeds=3)
    verdicts = (validate.Verdict(check, "mpc", FAIL, None, None, 3, nasty),
                validate.Verdict(check, "mpc", INCONCLUSIVE, None, None, 3, nasty))
    suite = validate.Suite(name="s\x02", path=validate.DEFAULT_SUITE, checks=())
    report = validate.Report(suite=suite, controller="user:\x1b[32mmake\x1b[0m",
                             verdicts=verdicts, elapsed_s=1.0, episodes=0)
    text = validate.junit_xml(report)
    root = ElementTree.fromstring(text.encode())  # a strict XML 1.0 parser (expat)
    failure = root.find("testcase/failure")
    assert failure.get("message") == "raised ValueError: bad\\x00byte\\x07 \\x0b\\ufffe end" \
        or "\\x00" in failure.get("message")
    assert "\x1b" not in text and root.find("testcase").get("name") == "a bold check\\x01"
    assert root.find("properties/property").get("value") == "user:make"


def test_reports_inside_the_kept_campaigns_are_refused(tmp_path, capsys):
    path = tmp_path / "ok.toml"
    path.write_text(CHECK)
    kept = tmp_path / "kept"
    assert main(["validate", str(path), "--out", str(kept), "--json",
                 str(kept / "seeds-4" / "campaign.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "inside --out" in err, err
    assert not kept.exists()


FREEFLYER_CHECK = '''
[[check]]
name = "the free-flyer lands"
scenario = "ff-wind"
metric = "final_position_error"
statistic = "median"
comparator = "<="
threshold = 0.1
seeds = 4
'''


@pytest.mark.parametrize("assignment, check, robot", [
    ("task.a_max=3", "the free-flyer lands", "robot freeflyer"),
    ("mpc.position_weight=2", "lands", "robot point-mass"),
])
def test_a_set_key_one_robot_lacks_names_the_check_and_its_robot(assignment, check, robot,
                                                                 tmp_path, capsys):
    path = tmp_path / "mixed.toml"
    path.write_text(CHECK + FREEFLYER_CHECK)
    assert main(["validate", str(path), "--set", assignment]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"--set: check {check!r} (scenario " in err and f", {robot}): unknown key" in err, err
    assert err.count("robot ") == 1, err  # said once
