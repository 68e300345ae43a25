"""What a campaign may ask for, checked before anything runs: its size, each episode's memory.

Apart from the scheduler (which imports pyarrow) so that a suite or a command line is checked
without it: `validate nope.toml` answers before the episode's code or Parquet is imported.
"""

from __future__ import annotations

from collections.abc import Sequence

from harness.errors import ParameterError
from harness.scenarios import Configuration
from harness.seeds import seed_range

# A campaign's rows and its list of pending chunks live in the parent's memory: ten million
# episodes (~2 GB of rows at ~200 B each, weeks of CPU at ~30 ms each) is beyond any use here.
MAX_EPISODES = 10_000_000


def check_size(n_configs: int, seeds: range) -> None:
    """Refuse a campaign too large to hold or with seeds beyond the int64 column.

    Raises:
      ParameterError: naming `seeds` (or `first_seed`) and the limit.
    """
    seed_range(seeds.start, len(seeds))
    episodes = n_configs * len(seeds)
    if episodes > MAX_EPISODES:
        raise ParameterError(f"{n_configs} configuration(s) x `seeds` {len(seeds)} = "
                             f"{episodes} "
                             f"episodes, over the limit of {MAX_EPISODES}; run fewer seeds "
                             f"(a median's interval narrows as 1/sqrt(seeds): 10 000 is "
                             f"plenty)")


def check_budgets(configs: Sequence[Configuration]) -> None:
    """Each configuration's episode must fit in memory, as `run` requires (harness.budget),
    before any plan is built or episode runs: a worker's MemoryError row, or the parent's
    out-of-memory kill, is not an answer.

    Raises:
      BudgetError: naming the configuration, the key and the limit.
    """
    from harness import budget
    from harness.errors import BudgetError

    for config in configs:
        try:
            budget.check(config.scenario, record=False)
        except BudgetError as error:
            raise BudgetError(f"{config.label}: {error}") from None
