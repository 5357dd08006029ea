"""Homogeneous uniaxial stretch of a compressible law with traction-free sides: the closed form the
material and large-strain tests hold the FEM and the laws against (a root in the lateral stretch)."""

import numpy as np
from scipy import optimize


def uniaxial(law, stretch, axis=0):
    """(P, t): nominal stress P (Pa) along ``axis`` at ``stretch`` and the lateral stretch t that makes the
    sides traction-free, for a `softfd_sim.materials.Material`."""
    def F(t):
        d = np.full(3, t)
        d[axis] = stretch
        return np.diag(d)
    side = (axis + 1) % 3
    t = optimize.brentq(lambda t: law.first_piola(F(t))[side, side], 0.3, 1.5, xtol=1e-14)
    return law.first_piola(F(t))[axis, axis], t
