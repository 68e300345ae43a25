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

import importlib

from harness.errors import SuiteError

# Each name loads its module on first use (PEP 562), as harness.campaign's do: `validate
# nope.toml` refuses before the verdicts' SciPy and pyarrow or the run's episode code load.
_LAZY = {
    **dict.fromkeys(("COMPARATORS", "DEFAULT_CONTROLLER", "METRICS", "STATISTICS",
                     "UNDER_TEST", "Check", "configuration_of", "controllers_of"), "check"),
    **dict.fromkeys(("Report", "json_report", "junit_xml", "table_text"), "report"),
    **dict.fromkeys(("controller_spec", "validate"), "run"),
    **dict.fromkeys(("DEFAULT_SUITE", "SUITES_DIR", "Suite", "load_suite", "under_test_of"),
                    "suite"),
    **dict.fromkeys(("FAIL", "INCONCLUSIVE", "PASS", "WORST", "Status", "Verdict", "judge",
                     "judge_interval", "seeds_to_decide"), "verdicts"),
}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    globals()[name] = value  # once: later lookups are plain attributes
    return value


__all__ = [
    "COMPARATORS", "DEFAULT_CONTROLLER", "DEFAULT_SUITE", "FAIL", "INCONCLUSIVE", "METRICS",
    "PASS", "STATISTICS", "SUITES_DIR", "UNDER_TEST", "WORST", "Check", "Report", "Status",
    "Suite", "SuiteError", "Verdict", "configuration_of", "controller_spec", "controllers_of",
    "judge", "judge_interval",
    "json_report", "junit_xml", "load_suite", "seeds_to_decide", "table_text", "under_test_of",
    "validate",
]
