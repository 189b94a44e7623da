"""Exact certificates of parameter-free checks: one value, decided beyond rounding (no box to cover).

A check is *parameter-free* on a requirement when its value is one number of the rig, not a worst
case over the uncertainty box: the QFT design check ``qft_nominal_design`` (DLS-QFT-001) evaluates
the single nominal loop L0 = G P0 against its Nichols-chart bounds.  There is nothing to search or
to bound over the box; what is left to prove is that floating point did not move the value across
the limit.  :func:`certify_exact` returns ``(lower, upper, worst, note)``: an interval proved to
contain the value, computed as below, or raises ``NotCertifiable`` with the reason.

``qft_nominal_design`` -- the rounding argument (docs/certificates.md, "Exact certificates")
    The value is min over the template frequencies of the signed margins of L0 above its tracking
    bound (omega_B) and outside its stability band (every omega_T with a forbidden band).  The
    stability band at omega is [min_i (x_lo_i - dm_i), max_i (x_hi_i - dm_i)] over the template's
    boundary points i, x_lo/x_hi the M-circle crossings of the ray at the point's phase; the margin
    max(g - hi, lo - g) (g = |L0| dB) is monotone in g, lo and hi, and so is the minimum over the
    frequencies: an enclosure of each input is an enclosure of the value.  Everything from the
    data below to the value is re-evaluated in arb ball arithmetic (python-flint, ``PREC`` bits,
    outward rounding: the balls are proved to contain the real-arithmetic results):

    * L0(j omega) = G(j omega) K_sv V0(j omega) (F/Q_L)(j omega) from the float coefficients of the
      controller, the nominal valve and the load actuator (each a float, exact as a real number);
      g = 20 log10 |L0|, and the phase arg L0 on the branch of the check's unwrapped phase (the
      branch is an integer number of turns: refused unless the float phase is within 1e-6 deg of
      the ball);
    * each boundary point's offset from the template's nominal point (float data) and its M-circle
      crossings (the quadratic of ``models.qft_bounds.m_circle_crossings``); whether a point's ray
      meets the circle is decided in the ball (refused if a ball straddles tangency);
    * the tracking bound at omega_B: the check's bisection result, a dyadic dB value on the 1 dB
      grid halved to 1e-4 dB (exactly representable), taken as computed.

    Taken as computed (the check's definition, not rounding): the templates (the face grids of
    ``models.qft_templates``, refined until successive boundaries move by less than tol_db /
    tol_deg -- a convergence test, not a bound on their distance to the continuous image of the
    box), the tracking bound's grid and bisection decisions, and the validity of the value (a
    stable nominal closed loop, from its computed poles; the stability certificate proves it over
    the whole box where the set has one).  The interval therefore contains the value of the check's
    definition for the exact nominal loop against its computed bounds; it is the hull of that ball
    and the check's own floating-point value (which it is refused without, beyond 1e-9 dB).
"""
from __future__ import annotations

import numpy as np

from dlsq.verification.certify.structure import NotCertifiable

__all__ = ["PROCEDURES", "METHOD", "PREC", "TOLERANCE", "certificate", "certify_exact", "qft_margin_ball"]

#: arb working precision (bits): ~60 significant digits
PREC = 200
#: the widest exact interval accepted (in the metric's unit): the balls are ~1e-50 wide
TOLERANCE = 1e-9

METHOD = {
    "qft_nominal_design": (
        "exact: parameter-free (the single nominal loop L0 = G P0 against its Nichols-chart bounds; no worst "
        "case over the box to cover): the margins re-evaluated in arb ball arithmetic (200 bits) from the "
        "float coefficients of G and P0 and the computed template boundary points and tracking bounds, "
        "hull with the check's own value; the templates (face grids converged to tol_db/tol_deg) and the "
        "tracking bisection are the check's definition, taken as computed (docs/certificates.md, "
        "\"Exact certificates\")"),
}
#: the exact (parameter-free) certificate procedures, by certifier name (a check declares one with
#: ``register(certifier=)``; ``certify.EXACT`` lists the checks that do)
PROCEDURES = tuple(METHOD)


def _poly(coeffs, s):
    from flint import acb

    out = acb(0)
    for c in coeffs:                       # Horner, descending powers
        out = out * s + acb(float(c))
    return out


def _ball_bounds(x) -> tuple:
    """(lower, upper) of an arb ball as exact arb points."""
    return x.lower(), x.upper()


def _down(x) -> float:
    """A float <= the exact arb point x."""
    return float(np.nextafter(float(x), -np.inf))      # float() is within one ulp: one step down is below


def _up(x) -> float:
    """A float >= the exact arb point x."""
    return float(np.nextafter(float(x), np.inf))


def qft_margin_ball(rig, options: dict, sample) -> tuple:
    """((lower, upper) of the check's value as exact arb points, float value, float frequency, kind)
    for the nominal sample ``sample`` (see the module docstring)."""
    from flint import acb, arb, ctx

    from dlsq.models.qft_bounds import tracking_bound
    from dlsq.models.qft_templates import BOUND_FREQUENCIES_RAD_S
    from dlsq.models.servo_valve import as_samples, valve_num_den
    from dlsq.verification.checks.qft import _margins, design_templates, renominal

    x = as_samples(sample)[:1]
    tpls = design_templates(rig, float(options["tol_db"]), float(options["tol_deg"]))
    tl = [renominal(t, rig, x[0]) for t in tpls]
    fl = _margins(rig, tl, x[0], float(options["m_db"]))          # the check's float computation
    vnum, vden = valve_num_den(x)
    fnum, fden = rig.actuator.force_per_flow_num_den()
    old = ctx.prec
    ctx.prec = PREC
    try:
        ten = arb(10)
        ln10 = ten.log()
        deg = arb.pi() / 180
        m2 = ten ** (arb(float(options["m_db"])) / 10)
        a = m2 - 1
        lo_v = hi_v = None                                        # the minimum's ball ends
        for k, tpl in enumerate(tl):
            w = float(tpl.omega_rad_s)
            s = acb(0, w)
            L0 = (_poly(rig.controller.num, s) / _poly(rig.controller.den, s) * acb(float(rig.actuator.amplifier_gain))
                  * _poly(vnum[0], s) / _poly(vden[0], s) * _poly(fnum, s) / _poly(fden, s))
            g = 20 * abs(L0).log() / ln10
            ph_f = float(fl.nominal_phase_deg[k])
            arg = L0.arg() / deg
            turns = round((ph_f - float(arg.mid())) / 360.0)
            ph = arg + 360 * turns
            if not abs(float(ph.mid()) - ph_f) < 1e-6 or float(ph.rad()) > 1e-6:
                raise NotCertifiable(f"the nominal loop's phase at {w:g} rad/s ({ph_f:.9g} deg) is not on a "
                                     "branch the ball decides")
            g_lo, g_hi = _ball_bounds(g)
            margins = []                                          # (lower, upper) per bound at w
            if any(np.isclose(w, wb) for wb in BOUND_FREQUENCIES_RAD_S):
                # the check's own bound at its phase (``nichols_margins``), else the same call
                b = fl.tracking_bound_db.get(tpl.omega_rad_s)
                b = float(tracking_bound(rig, w, [ph_f], template=tpl)[0] if b is None else b)
                margins.append((g_lo - arb(b), g_hi - arb(b)))
            nph, nmg = float(tpl.nominal[0]), float(tpl.nominal[1])
            band_lo = band_hi = None                              # ball ends of min lo_i, max hi_i
            for bph, bmg in tpl.boundary:
                dph = arb(float(bph)) - arb(nph)
                dmg = arb(float(bmg)) - arb(nmg)
                c = ((ph + dph) * deg).cos()
                bq = 2 * m2 * c
                disc = bq * bq - 4 * a * m2
                if not ((disc > 0 and c < 0) or disc < 0 or c > 0):
                    raise NotCertifiable(f"a template point at {w:g} rad/s is tangent to the M-circle within "
                                         "the ball's width: its part of the stability band is undecided")
                if not (disc > 0 and c < 0):
                    continue
                sq = disc.sqrt()
                xl = 20 * ((-bq - sq) / (2 * a)).log() / ln10 - dmg
                xh = 20 * ((-bq + sq) / (2 * a)).log() / ln10 - dmg
                ll, lu = _ball_bounds(xl)
                hl, hu = _ball_bounds(xh)
                band_lo = (ll, lu) if band_lo is None else (_amin(band_lo[0], ll), _amin(band_lo[1], lu))
                band_hi = (hl, hu) if band_hi is None else (_amax(band_hi[0], hl), _amax(band_hi[1], hu))
            if band_lo is not None:
                # margin = max(g - hi, lo - g): monotone, so the ends come from the ends
                margins.append((_amax(g_lo - band_hi[1], band_lo[0] - g_hi),
                                _amax(g_hi - band_hi[0], band_lo[1] - g_lo)))
            for ml, mu in margins:
                lo_v = ml if lo_v is None else _amin(lo_v, ml)
                hi_v = mu if hi_v is None else _amin(hi_v, mu)
        if lo_v is None:
            raise NotCertifiable("no bound at any template frequency: the value is undefined")
        return (_down(lo_v), _up(hi_v)), float(fl.worst_margin_db), float(fl.worst_omega_rad_s), fl.worst_kind
    finally:
        ctx.prec = old


def _amin(p, q):
    return p if p < q else q


def _amax(p, q):
    return p if p > q else q


def certify_exact(rig, spec, options: dict, sample) -> tuple:
    """(lower, upper, float value, note) of the parameter-free check ``spec`` at ``sample``; raises
    ``NotCertifiable`` when the value is not decided."""
    opts = {k: o.default for k, o in spec.options.items()}
    opts.update(options or {})
    if spec.certifier != "qft_nominal_design":
        raise NotCertifiable(f"no exact procedure for the check {spec.name!r}")
    m = spec(rig, np.asarray(sample, float)[None, :], target="nominal_loop", options=opts)
    if not bool(m.valid[0]):
        reason = m.reasons[0] if m.reasons is not None else "invalid"
        raise NotCertifiable(f"the value is undefined at the nominal point ({reason})")
    (lo, hi), value, at, kind = qft_margin_ball(rig, opts, sample)
    v = float(m.values[0])
    if not (lo - 1e-9 <= v <= hi + 1e-9):
        raise NotCertifiable(f"the check's value {v:.12g} dB lies outside the ball [{lo:.12g}, {hi:.12g}] dB "
                             "beyond 1e-9 dB: the floating-point evaluation is not confirmed")
    lower, upper = min(lo, v), max(hi, v)
    note = f"; {PREC}-bit arb ball [{lo:.12g}, {hi:.12g}] dB ({kind} bound at {at:g} rad/s)"
    return lower, upper, v, note


def certificate(rig, spec, options, criterion, incumbent, points):
    """The ``certify.Certificate`` (kind "exact") of a parameter-free check at its one point, or its
    refusal: ``certify.certify`` for the checks of ``certify.EXACT``; never raises."""
    from dlsq.verification.certify import Certificate, _decide, _refuse   # (the package imports this module)

    method = METHOD[spec.certifier]
    if points is not None and points != 1:
        return _refuse(method, f"the scope evaluates {points} points: the check is parameter-free, decided "
                               "exactly only on its one (nominal) point", TOLERANCE, "exact")
    x = np.asarray(incumbent[1] if incumbent is not None else rig.nominal(), float).reshape(-1)
    try:
        lower, upper, _, note = certify_exact(rig, spec, options, x)
    except NotCertifiable as exc:
        return _refuse(method, str(exc), TOLERANCE, "exact")
    except Exception as exc:  # a proof that crashes proves nothing
        return _refuse(method, f"certificate not computed: {type(exc).__name__}: {exc}", TOLERANCE, "exact")
    if not upper - lower <= TOLERANCE:
        return Certificate(False, method, lower, upper, TOLERANCE, 0, 0, None, None,
                           f"the exact interval [{lower:.12g}, {upper:.12g}] is wider than {TOLERANCE:g}",
                           tuple(float(v) for v in x), kind="exact")
    sense = criterion.sense if criterion is not None else "min"
    verdict, why = _decide(lower, upper, criterion, sense)
    return Certificate(True, method, lower, upper, TOLERANCE, 0, 0, None, verdict, why + note,
                       tuple(float(v) for v in x),
                       np.zeros((0, 3, 2)), kind="exact")
