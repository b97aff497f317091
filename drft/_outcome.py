"""The one outcome classifier: full-stop, roll-out, ricochet, or unresolved.

Used for every trajectory, DRFT or DEM. The paper's definitions (after Wright et al. 2020):
full-stop, the impactor stays in its initial crater; roll-out, it leaves the crater keeping
contact with the surface; ricochet, it leaves the crater with no further contact.
Operationally, with lengths in impactor radii a and speeds in sqrt(g a):

- the crater starts where the disc first touches the surface (centre x there, x_c);
- the disc is airborne when its lowest point is at least `airborne_height` above the
  surface (higher than any contact with the surface reaches, so this needs no contact flag
  at that instant: a sample's flag may record a touch earlier in its interval); an airborne
  phase that never lands again, or lands more than `crater_length` beyond x_c, is a
  ricochet (one that falls back into the crater does not count);
- otherwise a disc whose centre ends more than `crater_length` beyond x_c rolled out (it
  left without flying: skimming hops lower than `airborne_height` count as contact), and
  one that comes to rest (speed below `rest_speed`) within it stopped;
- a trajectory with no contact, one still moving inside the crater at its end, or one the
  solver did not finish is `unresolved`, never a silent outcome.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._errors import check_positive

__all__ = ["OUTCOMES", "OutcomeThresholds", "classify"]

OUTCOMES = ("full-stop", "roll-out", "ricochet", "unresolved")


@dataclass(frozen=True)
class OutcomeThresholds:
    """Thresholds of the classifier, dimensionless.

    Attributes:
        crater_length: travel of the centre beyond the first-contact point that leaves the
            crater [a].
        airborne_height: height of the lowest point above the surface that counts as
            airborne [a] (DEM grains are ~0.16 a in radius).
        rest_speed: speed below which the disc is at rest [sqrt(g a)].
        rest_window, rest_spread: a disc whose centre moved less than `rest_spread` [a]
            (range of x and of z) over the final `rest_window` [sqrt(a/g)] is at rest too,
            whatever its speed: a disc glued into a cohesive DEM bed vibrates in place.
    """

    crater_length: float = 4.0
    airborne_height: float = 0.5
    rest_speed: float = 0.05
    rest_window: float = 1.0
    rest_spread: float = 0.1

    def __post_init__(self):
        check_positive("crater_length", self.crater_length)
        check_positive("airborne_height", self.airborne_height)
        check_positive("rest_speed", self.rest_speed)
        check_positive("rest_window", self.rest_window)
        check_positive("rest_spread", self.rest_spread)


def classify(
    x,
    bottom,
    contact,
    u,
    w,
    *,
    radius: float,
    g: float,
    t=None,
    finished: bool = True,
    thresholds: OutcomeThresholds = OutcomeThresholds(),
) -> str:
    """Outcome of one trajectory.

    Arguments:
        x: centre position along the impact direction, unwrapped [m] (samples in time order).
        bottom: height of the disc's lowest point above the local surface [m].
        contact: whether the disc touched the medium at or since the previous sample (DRFT:
            wetted since the last sample or bottom < 0; DEM: contact count averaged over the
            interval > 0 near the surface).
        u, w: velocity components [m/s].
        radius: impactor radius a [m]. g: gravity [m/s^2].
        t: sample times [s]; enables the positional rest test (`rest_window`).
        finished: False when the solver stopped before the trajectory's end (step limit).
        thresholds: the classifier's thresholds.

    Returns:
        One of `OUTCOMES`.
    """
    x, bottom, u, w = (np.asarray(v, dtype=float) for v in (x, bottom, u, w))
    t = np.full(len(x), np.nan) if t is None else np.asarray(t, dtype=float)
    contact = np.asarray(contact, dtype=bool)
    ok = np.isfinite(x) & np.isfinite(bottom) & np.isfinite(u) & np.isfinite(w)
    x, bottom, contact, u, w, t = x[ok], bottom[ok], contact[ok], u[ok], w[ok], t[ok]
    if not finished or len(x) == 0 or not contact.any():
        return "unresolved"
    a = radius
    crater = thresholds.crater_length * a
    i0 = int(np.argmax(contact))
    x_c = x[i0]
    airborne = bottom >= thresholds.airborne_height * a
    i = i0
    while True:
        later = np.nonzero(airborne[i:])[0]
        if len(later) == 0:
            break
        j = i + int(later[0])
        # Landing: the next contact below the airborne height (strictly after j, so the
        # scan always moves on).
        landing = np.nonzero(contact[j + 1 :] & ~airborne[j + 1 :])[0]
        if len(landing) == 0:
            return "ricochet"
        k = j + 1 + int(landing[0])
        if x[k] - x_c > crater:
            return "ricochet"
        i = k
    if x[-1] - x_c > crater:  # out of the crater without an airborne phase
        return "roll-out"
    at_rest = math.hypot(u[-1], w[-1]) < thresholds.rest_speed * math.sqrt(g * a)
    if not at_rest and np.isfinite(t).all() and t[-1] - t[0] >= thresholds.rest_window * math.sqrt(a / g):
        last = t >= t[-1] - thresholds.rest_window * math.sqrt(a / g)
        spread = max(np.ptp(x[last]), np.ptp(bottom[last]))
        at_rest = spread < thresholds.rest_spread * a
    if at_rest:
        return "roll-out" if x[-1] - x_c > crater else "full-stop"
    return "unresolved"
