"""The disturbance as a vector: z -> Weather equals seed -> Weather for the same normals, bit
for bit; the layout names what moves nothing; weather files replay and refuse what does not fit."""

import numpy as np
import pytest

from harness import scenarios
from harness.disturbance import (
    WeatherError,
    fit_weather,
    layout,
    read_weather,
    seed_normals,
    write_weather,
)
from harness.experiment import prepare, run_normals, run_seed
from harness.metrics import report
from harness.wind import (
    GaussianWind,
    draw_weather,
    ornstein_uhlenbeck,
    stream,
    weather_from_normals,
)


def untimed(data: dict) -> dict:
    """A run's JSON without its wall-clock figures (they differ between runs of one episode)."""
    out = {k: v for k, v in data.items() if k not in ("solve_ms", "act_ms")}
    out["plan"] = {k: v for k, v in data["plan"].items() if k != "solve_ms"}
    return out


def scenario(name, *overrides):
    return scenarios.with_overrides(scenarios.get(name), list(overrides))


def test_normals_give_the_seeds_weather_bit_for_bit():
    """Independently of the new path: the kicks as GaussianWind always drew them, the gusts
    as ornstein_uhlenbeck on the gusts' child stream."""
    gusty = scenario("mpc-gusts", "wind.gusts=force", "sim.plant=analytic")
    normals = seed_normals(gusty, 7)
    weather = weather_from_normals(gusty.wind, gusty.task.wind_covariance, normals,
                                   timestep=gusty.sim.timestep)
    np.testing.assert_array_equal(weather.kicks,
                                  GaussianWind(gusty.task.wind_covariance, 7).draws(51))
    expected = ornstein_uhlenbeck(stream(7, "gusts"), n_steps=5100, timestep=0.001,
                                  mean=gusty.wind.mean, std=gusty.wind.std, tau=gusty.wind.tau)
    np.testing.assert_array_equal(weather.gust, expected)
    again = draw_weather(gusty.wind, gusty.task.wind_covariance, 7, n_intervals=51,
                         steps_per_interval=100, timestep=0.001)
    np.testing.assert_array_equal(again.gust, weather.gust)
    # weather_from_normals is pure: the normals it was given are unchanged.
    np.testing.assert_array_equal(normals.gusts,
                                  stream(7, "gusts").standard_normal((5100, 2)))


def test_a_run_on_a_seeds_normals_is_the_seeded_run():
    noisy = scenario("mpc-noise", "sim.plant=analytic", "steps=8")
    setup = prepare(noisy)
    seeded = untimed(report(run_seed(setup, 3)))
    from_z = untimed(report(run_normals(setup, seed_normals(noisy, 3), seed=3)))
    assert seeded == from_z
    # The sensor noise is std * its normals, from the sensor stream.
    expected = stream(3, "sensor").standard_normal((8, 4)) * noisy.sensor.noise_std
    np.testing.assert_array_equal(seed_normals(noisy, 3).sensor * noisy.sensor.noise_std,
                                  expected)


def test_the_layout_names_the_coordinates_that_move_nothing():
    wind = layout(scenarios.get("mpc-wind"))
    # The seed's Sigma = diag(0, 0, 0.1, 0.1): the position rows of the kicks move nothing.
    assert wind.size == 51 * 4 and wind.n_active == 51 * 2
    assert wind.inert() == ["kicks px", "kicks py"]
    z = np.zeros(wind.size)
    z[0] = 100.0  # an inert coordinate: not in ||z||, and no kick
    z[2] = 3.0
    assert wind.norm(z) == 3.0
    kicks = weather_from_normals(scenarios.get("mpc-wind").wind,
                                 scenarios.get("mpc-wind").task.wind_covariance,
                                 wind.unflatten(z), timestep=0.001).kicks
    assert np.abs(kicks[:, :2]).max() == 0.0 and kicks[0, 2] == pytest.approx(3 * np.sqrt(0.1))
    gusts = layout(scenario("mpc-gusts", "wind.std=[0.8, 0]"))
    assert gusts.inert() == ["kicks px", "kicks py", "kicks vx", "kicks vy", "gusts y"]
    assert gusts.n_active == 5100
    noise = layout(scenario("mpc-noise", "replan_every=50"))
    assert noise.n_calls == 102 and noise.size == 51 * 4 + 102 * 4


def test_flatten_and_unflatten_are_inverse():
    shape = layout(scenario("mpc-noise", "steps=5"))
    z = np.random.default_rng(1).standard_normal(shape.size)
    np.testing.assert_array_equal(shape.flatten(shape.unflatten(z)), z)
    with pytest.raises(ValueError, match="coordinates"):
        shape.unflatten(z[:-1])


def test_a_weather_file_replays_bit_for_bit_and_refuses_what_does_not_fit(tmp_path):
    wind = scenario("mpc-wind", "sim.plant=analytic", "steps=10")
    z = np.random.default_rng(2).standard_normal(layout(wind).size) * 2
    normals = layout(wind).unflatten(z)
    path = write_weather(tmp_path / "w.npz", wind, normals, source="test")
    found = read_weather(path)
    assert found.beta == pytest.approx(np.linalg.norm(z.reshape(10, 4)[:, 2:]))
    setup = prepare(wind)
    assert untimed(report(run_normals(setup, fit_weather(found, wind, path=path)))) == \
        untimed(report(run_normals(setup, normals)))
    # Another controller flies the same wind: allowed.
    fit_weather(found, scenario("mpc-wind", "sim.plant=analytic", "steps=10",
                                "controller=tvlqr"), path=path)
    for other, key in ((scenario("mpc-wind", "steps=11"), "steps"),
                       (scenario("mpc-wind", "steps=10", "task.dt=0.2"), "task.dt"),
                       (scenario("mpc-gusts", "steps=10"), "task.wind_covariance")):
        with pytest.raises(WeatherError, match=key):
            fit_weather(found, other, path=path)


@pytest.mark.parametrize("content, why", [(b"not an npz", "not a weather file"),
                                          (None, "no such file")])
def test_a_broken_weather_file_is_one_line(tmp_path, content, why):
    path = tmp_path / "bad.npz"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(WeatherError, match=why) as error:
        read_weather(path)
    assert "\n" not in str(error.value) and str(path) in str(error.value)


def test_a_weather_file_with_non_finite_normals_is_refused(tmp_path):
    np.savez(tmp_path / "nan.npz", meta=np.array('{"format": 1, "scenario": "mpc-wind", '
                                                 '"config": {}, "config_hash": "x", '
                                                 '"source": "x", "beta": 0}'),
             kicks_normals=np.full((51, 4), np.nan))
    with pytest.raises(WeatherError, match="finite"):
        read_weather(tmp_path / "nan.npz")
