"""Verdicts: a suite of statistical checks, run as campaigns, each PASS, FAIL or INCONCLUSIVE.

A suite is a TOML file parsed into frozen Check values; a verdict is a function of a campaign's
rows and a check; the table, the JSON report and the JUnit XML file are views of the verdicts.

  suite         Check, Suite, load_suite: TOML -> frozen checks, every field checked up front
  requirements  a suite's [[requirement]] tables and `requirement:NAME` metrics
  verdicts      judge, judge_interval, seeds_to_decide, Verdict (with its signed margin): rows
                + check -> verdict, pure
  stopping      judge_sequential: a check's verdict from its confidence sequence, at each look
  rounds        validate_sequential: rounds of episodes until every check is decided
  probability   probability checks: P(fails) < threshold on `estimate`'s 95 % interval, not
                on a campaign (parsed, run and judged there)
  report        Report (least_margin) and its views: table_text, json_report, junit_xml
  run           validate(suite, controller=name | factory | object, overrides, executor)

The `validate` command is harness/commands/validate.py: the only module that prints or names a
flag.

From Python (a tuner, a notebook, a test):

    report = validate(load_suite("my_suite.toml"), controller=my_package.make_controller,
                      overrides=("task.R=2",), fixed=True)
    report.least_margin, [(v.status, v.margin) for v in report.verdicts]
"""

from harness.errors import SuiteError
from harness.validate.check import (
    COMPARATORS,
    DEFAULT_CONTROLLER,
    METRICS,
    STATISTICS,
    UNDER_TEST,
    Check,
    configuration_of,
    controllers_of,
)
from harness.validate.report import Report, json_report, junit_xml, table_text
from harness.validate.run import controller_spec, validate
from harness.validate.suite import DEFAULT_SUITE, SUITES_DIR, Suite, load_suite, under_test_of
from harness.validate.verdicts import (
    FAIL,
    INCONCLUSIVE,
    PASS,
    WORST,
    Status,
    Verdict,
    judge,
    judge_interval,
    seeds_to_decide,
)

__all__ = [
    "COMPARATORS", "DEFAULT_CONTROLLER", "DEFAULT_SUITE", "FAIL", "INCONCLUSIVE", "METRICS",
    "PASS", "STATISTICS", "SUITES_DIR", "UNDER_TEST", "WORST", "Check", "Report", "Status",
    "Suite", "SuiteError", "Verdict", "configuration_of", "controller_spec", "controllers_of",
    "judge", "judge_interval",
    "json_report", "junit_xml", "load_suite", "seeds_to_decide", "table_text", "under_test_of",
    "validate",
]
