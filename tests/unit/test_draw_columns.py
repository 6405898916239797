"""The draws of many samples at once (a chunk's) against the draws of one sample: numpy's SeedSequence and
PCG64, every distribution, the first out-of-range draw's error, bit for bit."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from quadctl.campaign.sampling import (
    LogNormal,
    Normal,
    TruncNormal,
    Uncertainty,
    Uniform,
    draw_parameter_columns,
    draw_parameters,
    run_seed,
    run_seeds,
    scenario_key,
    seed_states,
)
from quadctl.errors import ConfigError
from quadctl.params import builtin_vehicle

#: Samples whose 32-bit words are at the edges (0, one byte, 16 bits, the top bit, the largest).
SAMPLES = np.array([0, 1, 2, 5, 255, 65_535, 65_536, 99_999, 2**31, 2**32 - 1, *range(1000, 1100)])


@pytest.mark.parametrize("entropy", [0, 1, 7, 2**32 + 3, 2**70 + 11, 12345678901234567890123456789012345678901])
@pytest.mark.parametrize("tail", [(0,), (1, 3), (2,), (1, 0)])
def test_seed_states_are_numpys(entropy: int, tail: tuple[int, ...]) -> None:
    """Every word of each sample's state is SeedSequence's, for run entropies of one word to several."""
    for name in ("a", "mass"):
        key = scenario_key(name)
        got = seed_states(entropy, (key,), SAMPLES, tail, 4)
        expected = np.array([np.random.SeedSequence(entropy, spawn_key=(key, int(k), *tail))
                             .generate_state(4, np.uint64) for k in SAMPLES])
        assert got.dtype == np.uint64
        np.testing.assert_array_equal(got, expected)


def test_seed_states_refuse_samples_of_two_words() -> None:
    with pytest.raises(ValueError, match="2\\^32"):
        seed_states(1, (2,), np.array([2**32]), (0,), 1)


def test_run_seeds_are_run_seed() -> None:
    assert run_seeds(5, "mass", SAMPLES).tolist() == [run_seed(5, "mass", int(k)) for k in SAMPLES]
    assert run_seeds(5, "mass", np.array([], dtype=np.int64)).size == 0


def _scenario(name: str, *uncertainty: Uncertainty) -> SimpleNamespace:
    return SimpleNamespace(name=name, uncertainty=uncertainty)


def test_draw_parameter_columns_are_draw_parameters_bit_for_bit() -> None:
    """Each distribution, relative or not, several parameters of one scenario: each value is draw_parameters'."""
    nominal = builtin_vehicle().model_params()
    scen = _scenario("mixed",
                     Uncertainty("mass", "normal", Normal(mean=1.0, sigma=0.05), True),
                     Uncertainty("Ix", "uniform", Uniform(low=0.9, high=1.1), True),
                     Uncertainty("Iy", "lognormal", LogNormal(median=1.0, sigma=0.1), True),
                     Uncertainty("Iz", "truncnormal", TruncNormal(mean=nominal.Iz, sigma=0.3 * nominal.Iz,
                                                                 low=0.5 * nominal.Iz, high=2.0 * nominal.Iz), False))
    samples = np.concatenate([np.arange(3000, 3500), SAMPLES[:10]])
    columns = draw_parameter_columns(3, scen, samples, nominal)
    expected = [draw_parameters(3, scen, int(k), nominal) for k in samples]
    assert list(columns) == ["mass", "Ix", "Iy", "Iz"]
    for name, values in columns.items():
        np.testing.assert_array_equal(values.view(np.uint64),
                                      np.array([e[name] for e in expected]).view(np.uint64), err_msg=name)


def test_draw_parameter_columns_raise_draw_parameters_error_of_the_first_sample() -> None:
    nominal = builtin_vehicle().model_params()
    scen = _scenario("wide", Uncertainty("Ix", "normal", Normal(mean=1.0, sigma=0.1), True),
                     Uncertainty("mass", "normal", Normal(mean=1.0, sigma=0.6), True))
    samples = np.arange(0, 200)
    first = None
    for k in samples:
        try:
            draw_parameters(3, scen, int(k), nominal)
        except ConfigError as exc:
            first = str(exc)
            break
    assert first is not None and "sample" in first
    with pytest.raises(ConfigError) as info:
        draw_parameter_columns(3, scen, samples, nominal)
    assert str(info.value) == first
