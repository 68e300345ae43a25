"""Finding failures instead of waiting for them: searches over the disturbance vector z.

  failure   `--fails` expressions as a margin g (< 0: the episode fails)
  points    batches of z run by the campaign executors within a budget (Evaluator)
  falsify   the most likely failure (least-norm failing z, beta = ||z||)
  estimate  the probability of a rare failure (subset sampling, plain Monte Carlo)
  command   the `falsify` and `estimate` commands: printing, files, exit codes
"""
