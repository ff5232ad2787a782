"""The predictor registry the CLI and the benchmark suite share."""

import pytest

from hri_gym.humans.prediction import ConstantVelocityPredictor, ZeroVelocityPredictor
from hri_gym.humans.prediction.registry import (
    ALIASES,
    PREDICTORS,
    VAE_PREDICTORS,
    canonical_name,
    make_predictor,
)


def test_names_aliases_and_errors() -> None:
    assert set(VAE_PREDICTORS) <= set(PREDICTORS)
    assert all(canonical_name(n) == n for n in PREDICTORS)
    assert {canonical_name(a) for a in ALIASES} == {"zero_velocity", "constant_velocity"}
    with pytest.raises(ValueError, match=r"unknown predictor 'constnat'.*did you mean 'constant'"):
        canonical_name("constnat")


def test_make_predictor_builds_each_numpy_one_and_borrows_the_vae_it_is_given() -> None:
    assert make_predictor("none") is None
    assert isinstance(make_predictor("zero_velocity"), ZeroVelocityPredictor)
    assert isinstance(make_predictor("zero"), ZeroVelocityPredictor)
    assert isinstance(make_predictor("constant_velocity"), ConstantVelocityPredictor)
    assert make_predictor("mlp") is not None
    sentinel = object()
    assert make_predictor("vae", vae=lambda: sentinel) is sentinel
    borrowed = make_predictor("const_vel_sigma", vae=lambda: ConstantVelocityPredictor())
    assert type(borrowed).__name__ == "BorrowedSigmaPredictor"
