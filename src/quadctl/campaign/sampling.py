"""Sampling a campaign: the distributions of uncertain parameters, deterministic seeds, sampled plants.

**Distributions.** An entry of ``[scenario.uncertainty]`` names a distribution
(:data:`DISTRIBUTIONS`, each a config section of its parameters) of the factor
applied to the nominal value (``relative``) or of the value itself
(:class:`Uncertainty`); one draw takes one number from the generator it is given.

**Seeds.** Every random number of a run comes from a
:class:`numpy.random.SeedSequence` with the campaign's ``seed`` as entropy
and a spawn key that names what it is for::

    (scenario key, sample, STREAM_RUN)                  -> the run's seed (wind, sensor noise)
    (scenario key, sample, STREAM_PARAMETER, field)     -> the draw of one uncertain parameter
    (scenario key, sample, STREAM_INITIAL_STATE)        -> the initial attitude state of an attitude run

where the scenario key is a 64-bit hash of the scenario's *name* (not its
position, so adding, removing or reordering scenarios leaves the draws of the
others unchanged) and ``field`` the parameter's index in
:data:`~quadctl.params.VEHICLE_FIELDS` (so making another parameter uncertain
leaves the draws of the others unchanged). The controller is not part of any
key: **common random numbers**, every controller flies sample i of a scenario
with the same plant and the same wind and noise, so controllers are compared
on identical draws.

**Initial states.** An attitude campaign's run starts from an :class:`InitialState`: a fixed attitude
state, or one drawn uniformly per component between two states (:func:`draw_initial_state`, six
uniform numbers from its own stream, common to the controllers like every other draw).

**Plants.** The sampled values replace the nominal ones in the plant's
:class:`~quadctl.params.ModelParams`; the controllers and the outer loop are
built on the nominal design, as a controller designed for the nominal vehicle
would fly the real one.

The runs' specs are built from these draws by :mod:`quadctl.campaign.runs`.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any, Protocol

import numpy as np

from quadctl.config import param, section, to_dict
from quadctl.errors import ConfigError
from quadctl.params import VEHICLE_FIELDS, FieldSpec, ModelParams


# --------------------------------------------------------------------------- distributions
class Distribution(Protocol):
    """What sampling needs from a distribution of :data:`DISTRIBUTIONS`."""

    def sample(self, rng: np.random.Generator) -> float:
        """One draw, from ``rng`` only."""
        ...

    def lowest(self) -> float:
        """The smallest value a draw can take (:data:`NORMAL_BOUND` standard deviations for a normal)."""
        ...


#: The largest magnitude of a standard normal draw of numpy's Generator: its ziggurat draws the tail beyond
#: r = 3.654 as r - ln(1 - U) / r with U a 53-bit uniform in [0, 1), so |Z| <= 3.654 + 53 ln 2 / 3.654 = 13.71.
#: A normal distribution farther than this many standard deviations from the edge of a parameter's range never
#: draws outside it, so its draws need no check before a sweep (:func:`quadctl.campaign.runs.check_draws`).
NORMAL_BOUND = 14.0

#: The unit of a distribution's parameters: they have none of their own (the uncertain parameter's unit, or
#: none if the distribution is of the relative factor).
DIST_UNIT = "unit of the parameter, none if relative"


def _centre_field(name: str, gt: float | None = None) -> Any:
    limits = {} if gt is None else {"gt": gt}
    return param(default=1.0, unit=DIST_UNIT, doc=f"{name}; default 1 if relative, else the nominal value", **limits)


def _sigma_field(doc: str) -> Any:
    return param(default=1.0, unit=DIST_UNIT, doc=doc, gt=0.0, required=True)


def _bound_field(doc: str) -> Any:
    return param(default=0.0, unit=DIST_UNIT, doc=doc, required=True)


def _check_interval(low: float, high: float, where: str) -> None:
    if not low < high:
        raise ConfigError(f"{where}.low = {low:g} must be below {where}.high = {high:g}")


@section("uncertainty.normal")
class Normal:
    """``dist = "normal"``: X = mean + sigma Z, Z standard normal."""

    mean: float = _centre_field("mean")
    sigma: float = _sigma_field("standard deviation")

    def sample(self, rng: np.random.Generator) -> float:
        """One draw (one standard normal from ``rng``)."""
        return self.mean + self.sigma * float(rng.standard_normal())

    def lowest(self) -> float:
        """mean - :data:`NORMAL_BOUND` sigma."""
        return self.mean - NORMAL_BOUND * self.sigma


@section("uncertainty.uniform")
class Uniform:
    """``dist = "uniform"``: X uniform on [low, high]."""

    low: float = _bound_field("lower end")
    high: float = _bound_field("upper end")

    def check(self, where: str) -> None:
        """low < high."""
        _check_interval(self.low, self.high, where)

    def sample(self, rng: np.random.Generator) -> float:
        """One draw (one uniform from ``rng``)."""
        return self.low + (self.high - self.low) * float(rng.random())

    def lowest(self) -> float:
        """low."""
        return self.low


@section("uncertainty.lognormal")
class LogNormal:
    """``dist = "lognormal"``: X = median exp(sigma Z), Z standard normal; always of the sign of median."""

    median: float = _centre_field("median", gt=0.0)
    sigma: float = _sigma_field("standard deviation of ln X")

    def sample(self, rng: np.random.Generator) -> float:
        """One draw (one standard normal from ``rng``)."""
        return self.median * math.exp(self.sigma * float(rng.standard_normal()))

    def lowest(self) -> float:
        """median exp(-:data:`NORMAL_BOUND` sigma)."""
        return self.median * math.exp(-NORMAL_BOUND * self.sigma)


#: Smallest probability a truncation interval must hold of its normal distribution.
MIN_TRUNCATED_MASS = 1e-9


def _normal_cdf(z: float) -> float:
    """The standard normal CDF, from the complementary error function (accurate in both tails)."""
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


@section("uncertainty.truncnormal")
class TruncNormal:
    """``dist = "truncnormal"``: the normal(mean, sigma) restricted to [low, high], by inverse CDF."""

    mean: float = _centre_field("mean of the untruncated normal")
    sigma: float = _sigma_field("standard deviation of the untruncated normal")
    low: float = _bound_field("lower truncation bound")
    high: float = _bound_field("upper truncation bound")

    def check(self, where: str) -> None:
        """low < high, and the interval holds a usable share of the normal's probability."""
        _check_interval(self.low, self.high, where)
        a, b = (self.low - self.mean) / self.sigma, (self.high - self.mean) / self.sigma
        mass = _normal_cdf(b) - _normal_cdf(a) if a < 0 else _normal_cdf(-a) - _normal_cdf(-b)
        if mass < MIN_TRUNCATED_MASS:
            raise ConfigError(
                f"{where}: [low, high] = [{self.low:g}, {self.high:g}] holds a probability of only "
                f"{mass:.3g} "
                f"of normal(mean {self.mean:g}, sigma {self.sigma:g}); move the bounds towards the mean"
            )

    def sample(self, rng: np.random.Generator) -> float:
        """One draw (one uniform from ``rng``, through the truncated inverse CDF)."""
        a, b = (self.low - self.mean) / self.sigma, (self.high - self.mean) / self.sigma
        x = self.mean + self.sigma * truncated_normal_ppf(float(rng.random()), a, b)
        return min(max(x, self.low), self.high)

    def lowest(self) -> float:
        """low."""
        return self.low


_STANDARD_NORMAL = NormalDist()


def truncated_normal_ppf(u: float, a: float, b: float) -> float:
    """The inverse CDF at ``u`` in [0, 1] of the standard normal restricted to [a, b] (a < b).

    Accurate in either tail: an interval right of 0 is mirrored to the left;
    there the CDF of the lower end is exact in floating point (math.erfc),
    and a probability above 1/2 is inverted through its complement, so the
    inverse (``statistics.NormalDist.inv_cdf``, Wichura's AS241, full double
    precision) never sees a probability rounded near 1.
    """
    if a > 0.0:
        return -truncated_normal_ppf(1.0 - u, -b, -a)
    pa, pb = _normal_cdf(a), _normal_cdf(b)
    p = pa + u * (pb - pa)
    if p <= 0.5:
        return a if p <= 0.0 else max(a, _STANDARD_NORMAL.inv_cdf(p))
    q = _normal_cdf(-b) + (1.0 - u) * (_normal_cdf(-a) - _normal_cdf(-b))
    return b if q <= 0.0 else min(b, -_STANDARD_NORMAL.inv_cdf(q))


#: The values of ``dist`` and their dataclasses.
DISTRIBUTIONS: dict[str, type[Any]] = {
    "normal": Normal,
    "uniform": Uniform,
    "lognormal": LogNormal,
    "truncnormal": TruncNormal,
}


@dataclass(frozen=True)
class Uncertainty:
    """One uncertain plant parameter: its distribution, of the factor (``relative``) or of the value."""

    parameter: str
    dist: str
    distribution: Distribution  # an instance of a class of DISTRIBUTIONS
    relative: bool

    def draw(self, rng: np.random.Generator, nominal: float) -> float:
        """The plant value for one run: nominal x X if relative, else X (the parameter's unit)."""
        x = self.distribution.sample(rng)
        return nominal * x if self.relative else x

    def lowest(self, nominal: float) -> float:
        """The smallest plant value a draw can give (the parameter's unit; ``nominal`` >= 0)."""
        x = self.distribution.lowest()
        return nominal * x if self.relative else x

    def to_json(self) -> dict[str, Any]:
        """The entry as a JSON-ready dict (every parameter resolved)."""
        return {"dist": self.dist, "relative": self.relative, **to_dict(self.distribution)}


def allowed_range(spec: FieldSpec) -> str:
    """'> 0 kg' or '>= 0 kg m^2': the physical range of a vehicle parameter."""
    return f"{'>=' if spec.allow_equal else '>'} {spec.minimum:g} {spec.unit}"


def in_range(value: float, spec: FieldSpec) -> bool:
    """Whether a value is allowed for the vehicle parameter ``spec``."""
    return math.isfinite(value) and (value > spec.minimum or (spec.allow_equal and value == spec.minimum))



#: The components of an attitude state, in order: angles (rad), then body rates (rad/s).
STATE_COMPONENTS: tuple[str, ...] = ("phi", "theta", "psi", "p", "q", "r")


@section("initial_state")
class InitialState:
    """The initial attitude state (phi, theta, psi in rad, p, q, r in rad/s) of an attitude campaign's runs:
    each component uniform on [low, high], fixed where low = high."""

    low: tuple[float, ...] = param(default=(0.0,) * 6, unit="rad, rad/s", doc="lowest phi, theta, psi, p, q, r",
                                   length=6, required=True)
    high: tuple[float, ...] = param(default=(0.0,) * 6, unit="rad, rad/s", doc="highest phi, theta, psi, p, q, r",
                                    length=6, required=True)

    def check(self, where: str) -> None:
        """low <= high in every component."""
        for name, lo, hi in zip(STATE_COMPONENTS, self.low, self.high, strict=True):
            if lo > hi:
                raise ConfigError(f"{where}.low = {lo:g} must not exceed {where}.high = {hi:g} ({name})")

    @property
    def fixed(self) -> bool:
        """Whether every component is fixed (low = high): the runs draw nothing."""
        return self.low == self.high

    def to_json(self) -> Any:
        """The fixed state as a list, or ``{"low": [...], "high": [...]}``."""
        return list(self.low) if self.fixed else to_dict(self)


# --------------------------------------------------------------------------- seeds and draws
#: Spawn-key tags of the kinds of stream.
STREAM_RUN = 0
STREAM_PARAMETER = 1
STREAM_INITIAL_STATE = 2

_FIELD_INDEX: dict[str, int] = {f.name: i for i, f in enumerate(VEHICLE_FIELDS)}
_SPEC = {f.name: f for f in VEHICLE_FIELDS}


def scenario_key(name: str) -> int:
    """A 64-bit integer from a scenario's name (the first 8 bytes of its SHA-256, little-endian)."""
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "little")


def run_seed(campaign_seed: int, scenario: str, sample: int) -> int:
    """The seed of sample ``sample`` of ``scenario``: an integer in [0, 2^63), a signed 64-bit column."""
    ss = np.random.SeedSequence(campaign_seed, spawn_key=(scenario_key(scenario), sample, STREAM_RUN))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


class UncertainScenario(Protocol):
    """What a draw needs of a scenario (:class:`quadctl.campaign.config.Scenario`): its name and its
    uncertain parameters."""

    @property
    def name(self) -> str:
        """The scenario's name (its draws' spawn key)."""
        ...

    @property
    def uncertainty(self) -> tuple[Uncertainty, ...]:
        """Its uncertain parameters."""
        ...


def draw_parameters(
    campaign_seed: int, scenario: UncertainScenario, sample: int, nominal: ModelParams
) -> dict[str, float]:
    """The sampled plant values of sample ``sample`` of ``scenario``: parameter name -> value (SI).

    Raises :class:`ConfigError` naming the scenario's field if a draw leaves
    the parameter's physical range (possible with an unbounded normal).
    """
    key = scenario_key(scenario.name)
    values: dict[str, float] = {}
    for unc in scenario.uncertainty:
        p = unc.parameter
        ss = np.random.SeedSequence(campaign_seed, spawn_key=(key, sample, STREAM_PARAMETER, _FIELD_INDEX[p]))
        value = unc.draw(np.random.default_rng(ss), float(getattr(nominal, p)))
        if not in_range(value, _SPEC[p]):
            raise _out_of_range(scenario, sample, p, value)
        values[p] = value
    return values


def _out_of_range(scenario: UncertainScenario, sample: int, p: str, value: float) -> ConfigError:
    """The error of a draw of ``p`` outside its physical range."""
    return ConfigError(
        f"scenario '{scenario.name}'.uncertainty.{p}: sample {sample} draws {p} = {value:.6g} "
        f"{_SPEC[p].unit}, outside {allowed_range(_SPEC[p])}; narrow the distribution or use "
        "truncnormal or lognormal"
    )


# --------------------------------------------------------------------------- the draws of many samples at once
#: The constants of numpy's SeedSequence (its entropy pool of 4 words, hashed and mixed as 32-bit words).
_POOL_SIZE = 4
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_MULT_L, _MIX_MULT_R = 0xCA01F9DD, 0x4973F715
_MASK32 = 0xFFFF_FFFF
_MASK128 = (1 << 128) - 1
#: PCG64's multiplier (numpy's PCG64 is the 128-bit PCG XSL-RR generator).
_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645


def _uint32_words(value: int) -> list[int]:
    """A non-negative integer as SeedSequence reads it: 32-bit words, the lowest first (``[0]`` for 0)."""
    words = []
    while value > 0:
        words.append(value & _MASK32)
        value >>= 32
    return words or [0]


def seed_states(entropy: int, spawn_key: tuple[int, ...], samples: np.ndarray, tail: tuple[int, ...],
                n_words: int) -> np.ndarray:
    """``SeedSequence(entropy, spawn_key=(*spawn_key, k, *tail)).generate_state(n_words, np.uint64)`` for each
    ``k`` of ``samples`` (each in [0, 2^32)), as one (samples, n_words) uint64 array: numpy's algorithm (hash
    the assembled words into a pool of 4, mix the pool, hash it out) on columns of 32-bit words, one per
    sample, so a chunk's seeds cost a few hundred array operations instead of one SeedSequence per run."""
    k = np.asarray(samples, dtype=np.int64).reshape(-1)
    if k.size and not (0 <= int(k.min()) and int(k.max()) <= _MASK32):
        raise ValueError("seed_states draws samples in [0, 2^32) only")
    run = _uint32_words(entropy)
    spawn = [w for v in spawn_key for w in _uint32_words(v)]
    if len(run) < _POOL_SIZE:  # numpy pads the run entropy to the pool when there is a spawn key
        run += [0] * (_POOL_SIZE - len(run))
    fixed = [np.full(k.size, w, dtype=np.uint32) for w in run + spawn]
    rest = [np.full(k.size, w, dtype=np.uint32) for v in tail for w in _uint32_words(v)]
    words = [*fixed, k.astype(np.uint32), *rest]
    hash_const = _INIT_A

    def hashmix(value: np.ndarray) -> np.ndarray:
        nonlocal hash_const
        value = value ^ np.uint32(hash_const)
        hash_const = (hash_const * _MULT_A) & _MASK32
        value = value * np.uint32(hash_const)
        return value ^ (value >> np.uint32(16))

    def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        result = np.uint32(_MIX_MULT_L) * x - np.uint32(_MIX_MULT_R) * y
        return result ^ (result >> np.uint32(16))

    zero = np.zeros(k.size, dtype=np.uint32)
    pool = [hashmix(words[i] if i < len(words) else zero) for i in range(_POOL_SIZE)]
    for src in range(_POOL_SIZE):
        for dst in range(_POOL_SIZE):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    for src in range(_POOL_SIZE, len(words)):
        for dst in range(_POOL_SIZE):
            pool[dst] = mix(pool[dst], hashmix(words[src]))
    out = np.empty((k.size, 2 * n_words), dtype=np.uint32)
    hash_const = _INIT_B
    for i in range(2 * n_words):
        value = pool[i % _POOL_SIZE] ^ np.uint32(hash_const)
        hash_const = (hash_const * _MULT_B) & _MASK32
        value = value * np.uint32(hash_const)
        out[:, i] = value ^ (value >> np.uint32(16))
    return out[:, 0::2].astype(np.uint64) | (out[:, 1::2].astype(np.uint64) << np.uint64(32))


def run_seeds(campaign_seed: int, scenario: str, samples: np.ndarray) -> np.ndarray:
    """:func:`run_seed` of each sample of ``samples`` (int64), computed as one array."""
    state = seed_states(campaign_seed, (scenario_key(scenario),), samples, (STREAM_RUN,), 1)
    return (state[:, 0] >> np.uint64(1)).astype(np.int64)


def _pcg64_state(words: list[int]) -> tuple[int, int]:
    """(state, increment) of ``np.random.PCG64`` seeded with a seed sequence whose ``generate_state(4, np.uint64)``
    is ``words``: PCG's seeding (state 0, increment 2 i + 1, one step, the seed added, one step)."""
    seed, inc = (words[0] << 64) | words[1], (((words[2] << 64) | words[3]) << 1 | 1) & _MASK128
    return ((inc + seed) * _PCG_MULT + inc) & _MASK128, inc


def draw_parameter_columns(campaign_seed: int, scenario: UncertainScenario, samples: np.ndarray,
                           nominal: ModelParams) -> dict[str, np.ndarray]:
    """:func:`draw_parameters` of each sample of ``samples``, as one array of values per parameter: the streams'
    seeds computed as arrays (:func:`seed_states`), then each value drawn, as :func:`draw_parameters` draws it,
    from one generator put in the state its own stream starts in. The same ConfigError as
    :func:`draw_parameters` for the first sample (in ``samples``' order) that draws a value out of range."""
    k = np.asarray(samples, dtype=np.int64).reshape(-1)
    key = scenario_key(scenario.name)
    bits = np.random.PCG64()
    rng = np.random.Generator(bits)
    columns: dict[str, np.ndarray] = {}
    for unc in scenario.uncertainty:
        p = unc.parameter
        states = seed_states(campaign_seed, (key,), k, (STREAM_PARAMETER, _FIELD_INDEX[p]), 4).tolist()
        centre = float(getattr(nominal, p))
        values = np.empty(k.size)
        for i, words in enumerate(states):
            state, inc = _pcg64_state(words)
            bits.state = {"bit_generator": "PCG64", "state": {"state": state, "inc": inc}, "has_uint32": 0,
                          "uinteger": 0}
            values[i] = unc.draw(rng, centre)
        columns[p] = values
    bad = np.zeros(k.size, dtype=bool)
    for p, values in columns.items():
        bad |= ~np.array([in_range(v, _SPEC[p]) for v in values.tolist()], dtype=bool)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        p = next(p for p, values in columns.items() if not in_range(float(values[i]), _SPEC[p]))
        raise _out_of_range(scenario, int(k[i]), p, float(columns[p][i]))
    return columns


def draw_initial_state(campaign_seed: int, scenario: str, sample: int, state: InitialState) -> tuple[float, ...]:
    """The initial attitude state (rad, rad/s) of sample ``sample`` of ``scenario``: ``state`` drawn (each
    component low + (high - low) U, U uniform on [0, 1)), or its fixed value without a draw."""
    if state.fixed:
        return state.low
    ss = np.random.SeedSequence(campaign_seed, spawn_key=(scenario_key(scenario), sample, STREAM_INITIAL_STATE))
    u = np.random.default_rng(ss).random(len(STATE_COMPONENTS))
    return tuple(lo + (hi - lo) * float(x) for lo, hi, x in zip(state.low, state.high, u, strict=True))


__all__ = [
    "DISTRIBUTIONS",
    "MIN_TRUNCATED_MASS",
    "NORMAL_BOUND",
    "STATE_COMPONENTS",
    "STREAM_INITIAL_STATE",
    "STREAM_PARAMETER",
    "STREAM_RUN",
    "Distribution",
    "InitialState",
    "LogNormal",
    "Normal",
    "TruncNormal",
    "Uncertainty",
    "UncertainScenario",
    "Uniform",
    "allowed_range",
    "draw_initial_state",
    "draw_parameter_columns",
    "draw_parameters",
    "in_range",
    "run_seed",
    "run_seeds",
    "scenario_key",
    "seed_states",
    "truncated_normal_ppf",
]
