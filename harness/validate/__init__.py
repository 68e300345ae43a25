"""Verdicts: a suite of statistical checks, run as campaigns, each PASS, FAIL or INCONCLUSIVE.

A suite is a TOML file parsed into frozen Check values; a verdict is a function of a campaign's
rows and a check; the table, the JSON report and the JUnit XML file are views of the verdicts.

  suite     Check, Suite, load_suite: TOML -> frozen checks, every field checked up front
  verdicts  judge, judge_interval, seeds_to_decide, Verdict: rows + check -> verdict, pure
  report    Report and its views: table_text, json_report, junit_xml
  run       validate(): each configuration's campaign once, then every check judged
  command   `python -m harness validate`: the only module that prints or names a flag
"""

from harness.errors import SuiteError
from harness.validate.report import Report, json_report, junit_xml, table_text
from harness.validate.run import validate
from harness.validate.suite import (
    COMPARATORS,
    DEFAULT_CONTROLLER,
    DEFAULT_SUITE,
    METRICS,
    STATISTICS,
    SUITES_DIR,
    UNDER_TEST,
    Check,
    Suite,
    configuration_of,
    controllers_of,
    load_suite,
)
from harness.validate.verdicts import (
    FAIL,
    INCONCLUSIVE,
    PASS,
    WORST,
    Verdict,
    judge,
    judge_interval,
    seeds_to_decide,
)

__all__ = [
    "COMPARATORS", "DEFAULT_CONTROLLER", "DEFAULT_SUITE", "FAIL", "INCONCLUSIVE", "METRICS",
    "PASS", "STATISTICS", "SUITES_DIR", "UNDER_TEST", "WORST", "Check", "Report", "Suite",
    "SuiteError", "Verdict", "configuration_of", "controllers_of", "judge", "judge_interval",
    "json_report", "junit_xml", "load_suite", "seeds_to_decide", "table_text", "validate",
]
