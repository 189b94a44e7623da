"""The ``dlsq`` command line's argument types: each a converter that names the value it refuses
(``argparse`` turns the error into exit code 2 with the option named)."""
from __future__ import annotations

import argparse

from dlsq.verification.requirements.model import MAX_RANDOM_SAMPLES

__all__ = ["positive_int", "sample_count", "nonnegative_int", "nonnegative_float", "MAX_SAMPLES"]

#: Upper limit of ``--samples`` (the requirement schema's limit on ``scope.random`` too): the
#: evaluation is chunked (bounded memory), so the limit bounds the run time (about 4 minutes per
#: analysis requirement at 10^6 samples on one core).
MAX_SAMPLES = MAX_RANDOM_SAMPLES


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def sample_count(text: str) -> int:
    v = positive_int(text)
    if v > MAX_SAMPLES:
        raise argparse.ArgumentTypeError(f"at most {MAX_SAMPLES} samples per requirement, got {text!r} "
                                         "(the evaluation time grows linearly with the count)")
    return v


def nonnegative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v
