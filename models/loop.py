"""Loop algebra for batches of plants: L = G P, T = F L/(1+L), S = 1/(1+L) (two-DOF, Fig. 3).

``Loops`` holds coefficient arrays (n, k) in descending powers of s (rad/s).  Frequency
responses are evaluated factor-wise from the physics (``frequency_response``), which is better
conditioned than evaluating the degree-10 polynomials.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .load_actuator import LoadActuator, plant_freqresp, plant_num_den
from .tf import RationalTF, polyadd_batch, polymul_batch

__all__ = ["Loops", "build_loops", "feedback_loops", "FrequencyResponse", "frequency_response"]


@dataclass(frozen=True)
class Loops:
    plant_num: np.ndarray | None   # P (None when the loop was given as L directly)
    plant_den: np.ndarray | None
    open_num: np.ndarray      # L = G P
    open_den: np.ndarray
    closed_num: np.ndarray    # T = F L / (1 + L)
    closed_den: np.ndarray
    sens_num: np.ndarray      # S = 1 / (1 + L)
    sens_den: np.ndarray
    char_poly: np.ndarray     # den(L) + num(L): the feedback loop's characteristic polynomial

    def __len__(self) -> int:
        return self.open_num.shape[0]


def feedback_loops(open_num, open_den, pre_num=None, pre_den=None, *, plant=(None, None)) -> Loops:
    """Unity feedback around L = open_num/open_den with pre-filter F = pre_num/pre_den (1 if None).

    char = den L + num L (unreduced: a cancellation between factors of L still shows in its roots),
    T = F L/(1+L) = (num F num L) / (den F char), S = den L / char.  Rows (n, k), descending powers
    of s; a single row broadcasts.
    """
    lnum, lden = np.atleast_2d(np.asarray(open_num, dtype=float)), np.atleast_2d(np.asarray(open_den, dtype=float))
    char = polyadd_batch(lden, lnum)
    fnum = np.array([1.0]) if pre_num is None else np.asarray(pre_num, dtype=float)
    fden = np.array([1.0]) if pre_den is None else np.asarray(pre_den, dtype=float)
    tnum = polymul_batch(fnum, lnum)
    tden = polymul_batch(fden, char)
    n = char.shape[0]
    lnum, lden = np.broadcast_to(lnum, (n, lnum.shape[1])), np.broadcast_to(lden, (n, lden.shape[1]))
    return Loops(plant[0], plant[1], lnum, lden, tnum, tden, lden, char, char)


def build_loops(act: LoadActuator, controller: RationalTF, prefilter: RationalTF | None, samples) -> Loops:
    """The rig's loops: L = G P with P from Eqs. 3-8, then :func:`feedback_loops`."""
    pnum, pden = plant_num_den(act, samples)
    lnum = polymul_batch(controller.num_array, pnum)
    lden = polymul_batch(controller.den_array, pden)
    return feedback_loops(lnum, lden, None if prefilter is None else prefilter.num_array,
                          None if prefilter is None else prefilter.den_array, plant=(pnum, pden))


@dataclass(frozen=True)
class FrequencyResponse:
    omega_rad_s: np.ndarray   # (m,)
    plant: np.ndarray         # P(j w), (n, m)
    open_loop: np.ndarray     # L(j w)
    complementary: np.ndarray  # L/(1+L), the M-circle quantity
    closed_loop: np.ndarray   # T = F L/(1+L)
    sensitivity: np.ndarray   # 1/(1+L)


def frequency_response(act: LoadActuator, controller: RationalTF, prefilter: RationalTF | None,
                       samples, omega_rad_s) -> FrequencyResponse:
    w = np.asarray(omega_rad_s, dtype=float)
    p = plant_freqresp(act, samples, w)
    g = controller.freqresp(w)[None, :]
    f = prefilter.freqresp(w)[None, :] if prefilter is not None else np.ones((1, w.size))
    l = g * p
    comp = l / (1.0 + l)
    return FrequencyResponse(w, p, l, comp, f * comp, 1.0 / (1.0 + l))
