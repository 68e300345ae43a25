"""Reports a reviewer opens in a browser (`validate --html`, `campaign --html`): a static
directory that opens from disk, its recordings openable in Rerun's web viewer through `view`.

  page      the template, the directory written whole, HTML helpers, replays of worst seeds
  verdicts  validate's report
  campaign  a campaign's report
"""

from harness.html_report.campaign import write_campaign_report
from harness.html_report.page import MARKER, check_target, judged_values, write_open_page
from harness.html_report.verdicts import write_validate_report

__all__ = ["MARKER", "check_target", "judged_values", "write_campaign_report",
           "write_open_page", "write_validate_report"]
