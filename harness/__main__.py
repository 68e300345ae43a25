"""`python -m harness`: harness.cli's entry, after starting the pool's fork server when the
command line asks for a command that runs on one.

The fork server preloads the episode code in its own process (~1.5 s of CPU: CVXPY, MuJoCo,
numba) and is what the first episode waits for; started here, before harness.cli and the
parser are imported (numpy and the scenarios, ~0.25 s), it runs beside them on the other core.
Only a head start: the command itself starts the server after parsing (harness.cli's
_pool_early) where this guess did not, and a command line the parser then refuses exits as
before, the server with it.
"""

import sys

from harness.commands.preamble import runs_on_a_local_pool  # neither imports numpy
from harness.parallel import start_fork_server

if runs_on_a_local_pool(sys.argv[1:]):
    start_fork_server()

from harness.cli import entry  # noqa: E402 (after the fork server has started)

entry()
