"""A ring-reinforced thick tube under internal pressure: the FEM's extension against the axisymmetric
solution (softfd_sim/README.md, "The reinforced tube"), issue #14 item 5.

One segment of the trunk alone: chamber radius A = 10 mm, outer radius B = 16 mm, 108 mm long with 6 mm
end walls, Ecoflex 00-30 (Yeoh, nu = 0.45) with tension-only hoop rings of line stiffness K = 6 kN/m on
the chamber's wall (`softfd_sim.rings`): the prototype-scale plant's reinforcement. Away from the ends a
long closed tube deforms as r(R), z = lambda Z, so its state is one function of R and one number;
minimising the potential of that reduced problem, finely discretised in R, is the reference. The strain
energy is written out here again, in the principal stretches (lambda_r, lambda_theta, lambda_z) =
(r', r / R, lambda), independently of `softfd_sim.materials` and `softfd_sim.rings`.
"""

import numpy as np
import pytest
from scipy.optimize import minimize

from softfd_sim.elasticity import Elasticity
from softfd_sim.implicit_euler import static_equilibrium
from softfd_sim.materials import Yeoh, bulk_modulus
from softfd_sim.elements import lumped_masses
from softfd_sim.mesh import hoop_edges, quadratic_mesh, tube_mesh
from softfd_sim.pneumatics import ChamberSurfaces
from softfd_sim.rings import Rings
from softfd_sim.trunk import ECOFLEX_00_30

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

A, B, LENGTH, END_WALL = 0.010, 0.016, 0.108, 0.006
POISSON, RING = 0.45, 6.0e3
C1, C2, C3 = ECOFLEX_00_30
MU = 2 * C1
KAPPA = bulk_modulus(MU, POISSON)
LAM = KAPPA + MU / 3 - 8 * C2


def energy_density(lr, lt, lz):
    """The stable Yeoh law in the principal stretches: W, J/m^3, and its derivatives (dW/dlr, dW/dlt,
    dW/dlz), Pa."""
    d = lr ** 2 + lt ** 2 + lz ** 2 - 3
    J = lr * lt * lz
    W = C1 * d + C2 * d ** 2 + C3 * d ** 3 - 2 * C1 * (J - 1) + LAM / 2 * (J - 1) ** 2
    df = C1 + 2 * C2 * d + 3 * C3 * d ** 2
    dJ = -2 * C1 + LAM * (J - 1)
    return W, (2 * df * lr + dJ * lt * lz, 2 * df * lt + dJ * lr * lz, 2 * df * lz + dJ * lr * lt)


def axisymmetric_solution(p, ring=RING, n=80):
    """(lambda, a): axial stretch and inner radius (m) of the long closed tube at gauge pressure p (Pa),
    with hoop rings of line stiffness ``ring`` (N/m) on its inner wall.

    Potential per unit rest length over 2 pi: int_A^B W(r', r/R, lambda) R dR + K A / 2 (a / A - 1)^2 (the
    rings, where taut) - p a^2 lambda / 2 (the gas's work on the lateral wall and the closed ends, V =
    pi a^2 lambda L_0), with r(R) piecewise linear on n
    intervals (midpoint rule), in units of mu and B, minimised over the displacements (lambda - 1, r - R):
    BFGS with the gradient, then Newton steps (the Hessian by central differences of the gradient) until
    the gradient is at round-off.
    """
    R = np.linspace(A, B, n + 1) / B
    Rm, dR = 0.5 * (R[1:] + R[:-1]), np.diff(R)
    weight = Rm * dR / MU
    k = ring / (MU * B)                                      # the rings' stiffness in units of mu B

    def potential(u):
        lz, r = 1 + u[0], R + u[1:]
        W, (Wr, Wt, Wz) = energy_density(np.diff(r) / dR, 0.5 * (r[1:] + r[:-1]) / Rm, lz)
        hoop = max(r[0] / R[0] - 1, 0.0)                     # the rings' strain, tension only
        grad = np.zeros_like(u)
        per_node = weight * (Wr / dR), weight * (Wt / (2 * Rm))
        grad[1:-1] -= per_node[0]
        grad[2:] += per_node[0]
        grad[1:-1] += per_node[1]
        grad[2:] += per_node[1]
        grad[0] = np.sum(weight * Wz) - p / MU * r[0] ** 2 / 2
        grad[1] += k * hoop - p / MU * r[0] * lz
        return np.sum(weight * W) + k * R[0] / 2 * hoop ** 2 - p / MU * r[0] ** 2 * lz / 2, grad

    u = minimize(potential, np.zeros(n + 2), jac=True, method='BFGS', options=dict(gtol=1e-9)).x
    gradient = lambda v: potential(v)[1]                      # noqa: E731
    for _ in range(4):
        h = 1e-7
        H = np.array([(gradient(u + h * e) - gradient(u - h * e)) / (2 * h) for e in np.eye(len(u))])
        u = u - np.linalg.solve(0.5 * (H + H.T), gradient(u))
    assert np.abs(gradient(u)).max() < 1e-11 * max(1.0, p / MU)
    return 1 + u[0], (R[0] + u[1]) * B


def test_the_reduced_problem_is_linear_elasticity_at_small_pressure():
    """Check of the reference itself: at 1 Pa and without rings the tube is Lame's closed-end tube (the
    axial strain, (1 - 2 nu) sigma_z / E, is 40x smaller than the hoop strain, so second-order terms show
    in it already at 50 Pa)."""
    p = 1.0
    lz, a = axisymmetric_solution(p, ring=0.0)
    E = 2 * MU * (1 + POISSON)
    # Lame: sigma_z = p A^2 / (B^2 - A^2) uniform; sigma_r + sigma_theta = 2 sigma_z at every radius
    sz = p * A ** 2 / (B ** 2 - A ** 2)
    assert lz - 1 == pytest.approx(sz * (1 - 2 * POISSON) / E, rel=1e-3)
    st_inner = sz * (B ** 2 + A ** 2) / A ** 2            # hoop stress at R = A
    u_inner = A * (st_inner - POISSON * (-p + sz)) / E
    assert a - A == pytest.approx(u_inner, rel=1e-3)


def tube_response(mesh, p):
    """(stretch of the middle third, inner radius at mid-height (m), inverted cells) of the FEM tube at p (Pa)."""
    rings = Rings.from_line_stiffness(mesh.nodes, *hoop_edges(mesh, np.zeros((1, 2)), A), RING)   # axis: z
    model = Elasticity(mesh.nodes, mesh.tets, Yeoh(c1=C1, c2=C2, c3=C3, bulk=KAPPA), rings=rings)
    chamber = ChamberSurfaces(mesh.chamber_faces, mesh.n_nodes)
    x, _ = static_equilibrium(lumped_masses(mesh.nodes, mesh.tets, 1070.0), model, mesh.fixed,
                              lambda y: chamber.forces(y, np.array([p])), mesh.nodes, tol=1e-6, max_steps=80, mixing=4)
    z = mesh.nodes[:, 2]
    levels = np.unique(z)
    z1, z2, z_mid = (levels[np.argmin(np.abs(levels - f * LENGTH))] for f in (1 / 3, 2 / 3, 1 / 2))
    stretch = (x[z == z2, 2].mean() - x[z == z1, 2].mean()) / (z2 - z1)
    inner = (z == z_mid) & np.isclose(np.linalg.norm(mesh.nodes[:, :2], axis=1), A)
    return stretch, np.linalg.norm(x[inner, :2], axis=1).mean(), model.inverted


def test_reinforced_tube_extends_as_the_axisymmetric_solution():
    """At 25 kPa the tube extends by 18 %; the FEM (36 around, 4 through the wall) within 5 % in extension
    (the mid-third's stretch; measured -0.8 %) and within 5 % in the inner radius's growth (a small
    difference, 0.44 mm on 10 mm; measured -1.2 %); no element inverted. (Coarser tubes: README.)"""
    p = 2.5e4
    stretch, radius, inverted = tube_response(tube_mesh(A, B, LENGTH, END_WALL, n_theta=36, n_wall=4, n_z=12), p)
    stretch_ref, radius_ref = axisymmetric_solution(p)
    print(f'extension {stretch - 1:.4f} (reference {stretch_ref - 1:.4f}), inner radius growth '
          f'{(radius - A) * 1e3:.3f} mm (reference {(radius_ref - A) * 1e3:.3f} mm)')
    assert inverted == 0
    assert stretch_ref - 1 > 0.15                          # large strain, where the laws differ from linear
    assert stretch < stretch_ref                            # linear tetrahedra: stiff near incompressibility
    assert stretch - 1 == pytest.approx(stretch_ref - 1, rel=0.05)
    assert radius - A == pytest.approx(radius_ref - A, rel=0.05)


def test_quadratic_tetrahedra_on_the_trunks_coarse_wall_match_it():
    """The trunk's default wall (12 around, 1 element through the 6 mm wall, 9 along): linear tetrahedra are
    6.1 % short in extension and 9.6 % in the inner radius's growth (README); quadratic ones (the middle
    nodes on the walls' circles) on the same mesh within 2 % in extension (measured -1.4 %) and 5 % in the
    radius (measured -4.1 %: the pressure acts on the chamber's 24-sided polygon, not its circle)."""
    p = 2.5e4
    linear = tube_mesh(A, B, LENGTH, END_WALL, n_theta=12, n_wall=1, n_z=9)
    stretch_ref, radius_ref = axisymmetric_solution(p)
    errors = {}
    for name, mesh in (('linear', linear), ('quadratic', quadratic_mesh(linear, [((0.0, 0.0), A), ((0.0, 0.0), B)]))):
        stretch, radius, inverted = tube_response(mesh, p)
        assert inverted == 0
        errors[name] = ((stretch - stretch_ref) / (stretch_ref - 1), (radius - radius_ref) / (radius_ref - A))
        print(f'{name}: extension {stretch - 1:.4f} (reference {stretch_ref - 1:.4f}), inner radius growth '
              f'{(radius - A) * 1e3:.3f} mm (reference {(radius_ref - A) * 1e3:.3f} mm)')
    assert abs(errors['linear'][1]) > 0.05                 # the coarse wall fails the tolerance with linear elements
    assert abs(errors['quadratic'][0]) < 0.02 and abs(errors['quadratic'][1]) < 0.05
    assert abs(errors['quadratic'][0]) < abs(errors['linear'][0]) / 2
