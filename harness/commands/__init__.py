"""The CLI's commands: each module turns parsed arguments into calls and prints the result.

  outputs      Outputs: the files a command means to write, for the error and Ctrl-C lines
  scenarios    list, show
  run          run and compare: one episode per scenario, a recording, JSON and PNG
  summary      the text run prints and the table compare prints
  check_model  check-model: is an MJCF plant the planning model?

campaign, validate, falsify/estimate and view keep their commands with their own code
(harness.campaign.command, harness.validate.command, harness.search.command, harness.view);
harness.cli parses, dispatches and maps errors to exit codes.
"""
