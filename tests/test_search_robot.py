"""falsify and estimate on robots other than the point mass, against exact answers.

The thrusterbot (docs/examples/thrusterbot, installed as a user's package) flown by a
controller that idles is a double integrator pushed only by the wind: kick k, a force F_k ~
N(0, 0.04 I) N held over interval k, and a force gust per unit mass g_j (an Ornstein-Uhlenbeck
process, linear in its normals) held over physics step j. With the physics step the control
interval (RK4 integrates a constant push exactly) the final position is

    p = x0 + sum_k c_k (F_k / m + g_k),    c_k = dt^2 (n - k - 1/2)

per axis, the same law on both: p ~ N(x0, sigma^2 I) with sigma computed below from the
robot's mass (2 kg), dt and the gust filter written out, independently of the harness's code.
So the failure ||p|| > R has the design point beta = (R - ||x0||) / sigma, along x0, and the
probability P = P(noncentral chi^2_2((||x0|| / sigma)^2) > (R / sigma)^2) exactly.
"""

from __future__ import annotations

import json
import math
import shlex

import numpy as np
import pytest
from scipy.stats import ncx2
from test_cli import in_a_scratch_directory  # noqa: F401 (autouse: a scratch directory)
from test_cli import run_cli as run
from test_own_robot import installed  # noqa: F401 (the thrusterbot as an installed package)

N, DT, MASS, VARIANCE = 20, 0.1, 2.0, 0.04  # intervals (task.duration=2), s, kg, N^2
GUST_STD, GUST_TAU = 0.02, 0.5  # m/s^2, s
X0 = np.array([-1.0, 0.5])  # the thrusterbot's start, at rest; its goal is the origin
OVERRIDES = [f"task.duration={N * DT:g}", f"sim.timestep={DT:g}", "wind.gusts=force",
             f"wind.std={GUST_STD:g}", f"wind.tau={GUST_TAU:g}"]
IDLE = """
import numpy as np


class Idle:
    def reset(self, task):
        pass

    def act(self, t, x):
        return np.zeros(4)


def make_idle():
    return Idle()
"""
# The final position's lever of the push held over interval k.
LEVERS = DT**2 * (N - np.arange(N) - 0.5)
# The gusts' filter: g = GUST_STD * FILTER @ xi, the first normal the stationary start.
PHI = math.exp(-DT / GUST_TAU)
FILTER = np.array([[PHI ** (j - i) * (1.0 if i == 0 else math.sqrt(1 - PHI**2)) if i <= j
                    else 0.0 for i in range(N)] for j in range(N)])
SIGMA = math.sqrt(VARIANCE / MASS**2 * LEVERS @ LEVERS
                  + GUST_STD**2 * np.sum((LEVERS @ FILTER) ** 2))


def final_position(kick_normals: np.ndarray, gust_normals: np.ndarray) -> np.ndarray:
    """p from the normals (N, 2) each, by the formula of the module doc (0.04 I has the root
    0.2 I: normal column j is channel j)."""
    kicks = math.sqrt(VARIANCE) * kick_normals / MASS
    gusts = GUST_STD * FILTER @ gust_normals
    return X0 + LEVERS @ (kicks + gusts)


@pytest.fixture
def idle_thrusterbot(installed):  # noqa: F811 (the fixture imported above)
    """The thrusterbot-wind configuration with the idle controller of a module on the path."""
    from harness.scenarios import configurations

    (installed / "idle_thrusters.py").write_text(IDLE)
    (configuration,) = configurations(["thrusterbot-wind"], overrides=OVERRIDES,
                                      controller="idle_thrusters:make_idle")
    return configuration


def test_the_exact_figures():
    assert SIGMA == pytest.approx(0.05815, abs=1e-5)
    # Without the gusts: the kicks' part alone, sum_j (j + 1/2)^2 = n (4 n^2 - 1) / 12.
    kicks_only = math.sqrt(VARIANCE) / MASS * DT**2 * math.sqrt(N * (4 * N**2 - 1) / 12)
    assert kicks_only == pytest.approx(math.sqrt(VARIANCE / MASS**2 * LEVERS @ LEVERS))
    # The filter's rows have the stationary variance 1.
    np.testing.assert_allclose(np.sum(FILTER**2, axis=1), 1.0, rtol=1e-12)


def test_the_layout_is_the_robots_channels(idle_thrusterbot):
    """z is N rows of the kicks' 2 normals, then N rows of the gusts' 2; a seed's normals give
    the episode the formula gives (the harness's run against the independent sum)."""
    from harness.disturbance import layout, seed_normals
    from harness.experiment import prepare, run_normals

    scenario = idle_thrusterbot.scenario
    shape = layout(scenario)
    assert [(name, size) for name, size, _ in shape.blocks()] == [("kicks", (N, 2)),
                                                                   ("gusts", (N, 2))]
    assert shape.n_active == 4 * N and shape.inert() == [] and shape.kick_names == ("Fx", "Fy")
    normals = seed_normals(scenario, 7)
    run = run_normals(prepare(scenario), normals)
    np.testing.assert_allclose(run.episode.physics_states[-1][:2],
                               final_position(normals.kicks, normals.gusts), atol=1e-13)


def test_falsify_meets_the_exact_design_point(idle_thrusterbot):
    """beta = (R - ||x0||) / sigma to the boundary's bisection (1e-4; measured 2e-9), and the
    design point's weather pushes the puck to the ring at R along x0, by the formula."""
    from harness.disturbance import layout
    from harness.parallel import inline_executor
    from harness.search.failure import parse_fails
    from harness.search.falsify import falsify
    from harness.search.points import Evaluator

    radius = float(np.linalg.norm(X0) + 3.5 * SIGMA)
    failure = parse_fails(f"final_position_error > {radius!r}", robot="thrusterbot")
    evaluator = Evaluator(idle_thrusterbot, failure, inline_executor(), budget=600)
    found = falsify(evaluator)
    assert found.found and found.converged, found.searched
    assert found.beta == pytest.approx(3.5, rel=1e-4)
    # z read by hand: the kicks' N x 2 normals row by row, then the gusts' (the documented
    # layout), not through Layout.unflatten, which the episodes read it by.
    z = evaluator.space.embed(found.y)[0]
    assert z.shape == (4 * N,) and layout(idle_thrusterbot.scenario).norm(z) == found.beta
    p = final_position(z[:2 * N].reshape(N, 2), z[2 * N:].reshape(N, 2))
    assert np.linalg.norm(p) == pytest.approx(radius, rel=1e-4)
    assert p @ X0 / (np.linalg.norm(p) * np.linalg.norm(X0)) == pytest.approx(1.0, abs=1e-6)


def test_estimate_covers_the_exact_probability(idle_thrusterbot):
    """Cross entropy at a small budget: its 95 % interval holds the exact P (7.4e-4)."""
    from harness.parallel import inline_executor
    from harness.search.estimate import estimate
    from harness.search.failure import parse_fails
    from harness.search.points import Evaluator

    radius = float(np.linalg.norm(X0) + 3.2 * SIGMA)
    exact = ncx2.sf((radius / SIGMA) ** 2, 2, (np.linalg.norm(X0) / SIGMA) ** 2)
    assert exact == pytest.approx(7.4e-4, rel=0.01)
    failure = parse_fails(f"final_position_error > {radius!r}", robot="thrusterbot")
    found = estimate(Evaluator(idle_thrusterbot, failure, inline_executor(), budget=1500),
                     method="ce", seed=0)
    assert found.reached and found.episodes == 1500
    assert found.ci[0] <= exact <= found.ci[1]
    assert found.probability == pytest.approx(exact, rel=0.3)


def test_the_free_flyers_kicks_are_named_in_the_roots_order():
    """Normal j of a kick multiplies the covariance root's column j, its eigenvector: for the
    free-flyer's diagonal (0.25, 0.25, 4e-4) the torque's first (the smallest variance)."""
    from harness import scenarios
    from harness.disturbance import layout
    from harness.wind import kicks_from_normals

    scenario = scenarios.get("ff-wind")
    shape = layout(scenario)
    assert shape.kick_names == ("torque", "Fy", "Fx") and shape.inert() == []
    channels = ("Fx", "Fy", "torque")
    for j, name in enumerate(shape.kick_names):
        kick = kicks_from_normals(np.eye(3)[j][None], scenario.task.wind_covariance)[0]
        assert channels[int(np.argmax(np.abs(kick)))] == name
    # A channel without variance moves nothing, and is named.
    silent = scenarios.with_overrides(scenario, ["task.wind_covariance=[0.25, 0, 4e-4]"])
    assert layout(silent).inert() == ["kicks Fy"]


# The MPC holding its pose: task.duration=4 is the least its SCvx plan's 40 intervals allow, and
# steps=20 flies the first 20 of them (20 x (3 kicks + 2 gust axes) = 100 search directions,
# half of the whole duration's: the one gradient iteration of falsify costs half the episodes,
# each half as long; 60 kick and 400 gust normals).
FF = ["--set", "task.x_start=[0, 0, 1.5707963267948966, 0, 0, 0]", "--set", "task.duration=4",
      "--set", "sim.timestep=0.01", "--set", "steps=20"]


def test_falsify_the_free_flyer_and_replay_its_weather(capsys, tmp_path):
    """The MPC in kicks (Fx, Fy, torque) and force gusts: a failure found by finite
    differences, its weather file replayed by `run` to the same margin, bit for bit."""
    code, out, _ = run(capsys, "falsify", "ff-wind", *FF, "--fails",
                       "final_position_error > 0.0005", "--budget", "110", "--workers", "2",
                       "--out", "found", "--json", "found.json", "--quiet")
    assert code == 1, out
    data = json.loads((tmp_path / "found.json").read_text())
    assert data["found"] and data["gradient"] == "fd" and data["model_passes"] == 0
    assert data["episodes"] <= 110 and "100 directions" in data["method"]
    value = data["metric"]["final_position_error"]
    assert value > 0.0005
    assert (tmp_path / "found" / "weather.npz").is_file()
    assert (tmp_path / "found" / "failure.rrd").is_file()
    meta = json.loads(str(np.load(tmp_path / "found" / "weather.npz")["meta"]))
    assert meta["scenario"] == "ff-wind" and meta["config"]["robot"] == "freeflyer"
    assert meta["beta"] == pytest.approx(data["beta"], rel=1e-12)
    words = shlex.split(data["replay"])
    assert words[:4] == ["python", "-m", "harness", "run"]
    code, _, _ = run(capsys, *words[3:], "--no-record", "--json", "replay.json")
    replayed = json.loads((tmp_path / "replay.json").read_text())
    assert replayed["final_position_error"] == value  # bit for bit
    assert replayed["seed"] is None and replayed["robot"] == "freeflyer"
    # Another controller of the same robot flies the same wind; another robot's is refused.
    assert run(capsys, "run", "ff-pd-wind", *FF, "--weather", "found/weather.npz",
               "--no-record")[0] == 0
    code, _, err = run(capsys, "run", "mpc-wind", "--weather", "found/weather.npz",
                       "--no-record")
    assert code == 2 and "made for robot 'freeflyer'" in err and err.count("\n") == 1
    # Its intervals are its task's duration: another is refused by name, not by a shape.
    code, _, err = run(capsys, "run", "ff-wind", *FF[:2], "--set", "task.duration=8", *FF[4:],
                       "--weather", "found/weather.npz", "--no-record")
    assert code == 2 and err.count("\n") == 1
    assert "was made for task.duration=4" in err and "--set task.duration=4" in err


@pytest.mark.parametrize("argv, said", [
    (["falsify", "ff-wind", "--fails", "realised_cost > 3"],
     "realised_cost is the point mass's, and a run of robot freeflyer does not report it"),
    (["estimate", "ff-wind", "--fails", "max_control_norm > 1"],
     "max_control_norm is the point mass's"),
    (["falsify", "mpc-wind", "--fails", "fuel > 1"],
     "fuel is measured on robots with thrusters, and a run of robot point-mass does not"),
    (["falsify", "ff-wind", "--fails", "final_position_error > 0.05", "--gradient", "model"],
     "--gradient model: the model pass differentiates the point mass's ideal ZOH plant"),
])
def test_bad_input_on_a_robot_is_one_line(capsys, argv, said):
    code, _, err = run(capsys, *argv, "--out", "never")
    assert code == 2 and said in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_the_robot_metrics_are_columns_of_a_real_run():
    """scalars_of(robot) against a free-flyer run's flattened JSON: each is a column with a
    value, and the point mass's own are none of its columns."""
    from harness import scenarios
    from harness.experiment import run_scenario
    from harness.metrics import POINT_MASS_SCALARS, flatten_metrics, report, scalars_of

    scenario = scenarios.with_overrides(scenarios.get("ff-wind"), FF[1::2])
    columns = flatten_metrics(report(run_scenario(scenario, seed=0)))
    assert set(scalars_of("freeflyer")) <= set(columns)
    assert all(columns[name] is not None for name in scalars_of("freeflyer"))
    assert not set(POINT_MASS_SCALARS) & set(columns)


def test_estimate_from_the_command_line_on_a_users_robot(idle_thrusterbot, capsys, tmp_path):
    """The installed thrusterbot and a user's controller module, found by the pool's worker as
    by this process: every episode a row of results.parquet, P by plain Monte Carlo."""
    import pyarrow.parquet as pq

    code, out, _ = run(capsys, "estimate", "thrusterbot-wind", "--controller",
                       "idle_thrusters:make_idle", *[w for o in OVERRIDES for w in ("--set", o)],
                       "--fails", f"final_position_error > {np.linalg.norm(X0):.6f}",
                       "--method", "mc", "--budget", "40", "--workers", "1", "--out", "est",
                       "--json", "p.json", "--quiet")
    assert code == 0, out
    data = json.loads((tmp_path / "p.json").read_text())
    rows = pq.read_table(tmp_path / "est" / "results.parquet").to_pydict()
    assert data["episodes"] == len(rows["point"]) == 40
    assert "fuel" in rows and "final_heading_error" in rows and "realised_cost" not in rows
    # The threshold is the start's distance: about half the winds end farther off.
    assert 8 <= data["failures_seen"] == sum(rows["failed"]) <= 32
