"""Total-Lagrangian 8-node hexahedron, 2x2x2 Gauss, standard or F-bar, vectorised over elements.

Node order (VTK/meshio), local coordinates (xi, eta, zeta) in [-1, 1]^3::

        7 -------- 6
       /|         /|        0 (-,-,-)  1 (+,-,-)  2 (+,+,-)  3 (-,+,-)
      4 -------- 5 |        4 (-,-,+)  5 (+,-,+)  6 (+,+,+)  7 (-,+,+)
      | 3 -------|-2
      |/         |/         element dof 3a + i is component i of node a
      0 -------- 1

Formulations (``formulation=``):

- ``"standard"``: ``F = I + u_a (x) G_a`` at each Gauss point (for bone and stiff solids).
- ``"fbar"`` (default; for nearly incompressible muscle): the modified gradient of Souza Neto
  et al. (1996), ``Fbar = theta F`` with ``theta = (Jbar / J)^(1/3)``, ``J = det F`` at the Gauss
  point and ``Jbar`` one volume change per element. We take ``Jbar = v / V = sum_q w_q J_q /
  sum_q w_q``, the element's mean dilatation, rather than ``det F`` at the centroid: with the
  centroid value the variational form below fails the patch test on distorted meshes (measured:
  5e-4 error in a linear patch test), with the mean it passes to rounding. The volume change is
  one value per element, which removes volumetric locking. We use the *variational*
  total-Lagrangian form: the internal force is the derivative of ``int Psi(Fbar) dV``, with
  ``Pbar = Fbar S(Fbar)``::

      f_ai = int Pbar : dFbar/du_ai dV,
      dFbar/du_ai = theta (e_i (x) G_a) + Fbar h_ai,   h_ai = (gbar_ai - g_ai) / 3,

  with the spatial gradients ``g_a = F^-T G_a`` at the point and ``gbar = d ln Jbar / du =
  sum_q w_q J_q g_q / sum_q w_q J_q``. Souza Neto's original weights the spatial virtual work
  instead (non-symmetric tangent); ours gives a *symmetric* tangent for every material with a
  symmetric ``D`` (hyperelastic ones, and the Hill muscle here), so that CG + AMG applies. The
  exact tangent is::

      K = int theta^2 [delta_ik G_a.Sbar G_b + Bbar^T D Bbar]
            + theta (h (x) (m + p) + (m + p) (x) h) + (c + s) h (x) h
            + s/3 (d2 ln Jbar + g_ak g_bi) dV
      d2 ln Jbar = sum_q omega_q (g_ai g_bk - g_ak g_bi)_q - gbar_ai gbar_bk,
      omega_q = w_q J_q / sum_q w_q J_q

  where ``Bbar`` is the strain-displacement operator built with ``Fbar`` (computed here through
  the first elasticity tensor ``A = Fbar D Fbar + I S``), ``p_ai = (Pbar G_a)_i``,
  ``m_ai = ((A:Fbar) G_a)_i``, ``s = Fbar:Pbar``, ``c = Fbar:A:Fbar``. For ``standard``:
  ``theta = 1``, ``h = 0``.

Kernel. Each term above is ``G_aJ X_iJkL G_bL`` at a point, or a per-element product of
``gbar``. With ``H = F^-T`` (so ``g_ai = G_aJ H_iJ``), ``Mm = A:Fbar + Pbar``
(``m_ai + p_ai = G_aJ Mm_iJ``) and ``h = (gbar - g) / 3`` expanded, one Gauss point
contributes ``K_ab,ik = G_aJ At_iJkL G_bL`` with the effective (major-symmetric) tensor::

    At = theta^2 w A - (theta w / 3)(H (x) Mm + Mm (x) H) + (hh / 9 + S3 omega) H (x) H
         + (w s / 3 - S3 omega) H_kJ H_iL,        hh = (c + s) w,  S3 = sum_q w_q s_q / 3

and the element adds ``gbar (x) V + V (x) gbar + (sum_q hh / 9 - S3) gbar (x) gbar`` with
``V_ai = sum_q G_aJ (theta w Mm_iJ / 3 - hh H_iJ / 9)``; the residual is ``f_ai = sum_q G_aJ
(theta w Pbar_iJ - w s H_iJ / 3) + S3 gbar_ai``. So F-bar costs one 9x9 update per point more
than ``standard``, not 24x24 ones. The contractions run as ``U_J(bik) = At_iJkL G_bL`` (for
``standard`` ``At = theta^2 w A`` is not formed: the factor scales G), then ``K_a(bik) +=
G_aJ U_J(bik)`` for two Gauss points per pass, over ``b >= a`` only: the row ``K[a, a:]`` is
contiguous (AVX2 FMAs, compiled with ``fastmath={"contract"}``: fused multiply-adds only, no
reassociation). The result is the 36 upper node-pair blocks ``K_ab`` (3,3), b >= a, of each
element (diagonal blocks mirrored: exactly symmetric), written for 128 elements at a time
(:meth:`Hex8Block.pair_chunks`, 330 kB) that the assembler scatters into the CSR data (both
``K_ab`` and ``K_ab^T``) while they are in cache; the (E,24,24) ``ke`` of :meth:`evaluate` is
built from them only when asked for. Small helpers (gather, F, det, inverse, the point law)
are inlined into the kernel (numba ``inline="always"``): a call per Gauss point passes every
array as a struct and stops optimisation across it. Stateless built-in laws
(:mod:`solver.materials.elastic`) give S and ``A`` in closed form inside the kernel
(``point_law``), so D never goes through memory; other materials return (S, D) arrays from
``Material.evaluate``.

With the mean dilatation, ``fbar`` is the mean-dilatation Q1P0 element (Simo, Taylor & Pister
1985) with its pressure condensed out, for any strain energy (docs/solver.md, "Nearly
incompressible muscle"). Inside an element that form leaves the det F of the single Gauss points
free but for the isochoric shape change it implies. A material may therefore carry
``volume_stabilisation`` ``k_s`` (MPa; ``hill_muscle``), and an ``fbar`` block then adds the
energy ``int k_s/2 (ln J)^2 dV`` at the points' own ``J = det F``: the standard kernel with the
neo-Hookean point law at ``mu = 0``, ``lambda = k_s`` (S = k_s ln J C^-1), whose node-pair
blocks and forces are added to F-bar's (one more kernel pass per piece).

Augmented Lagrangian (Simo & Taylor 1991, Comput Methods Appl Mech Eng 85:273-310; FEBio's
``laugon``). An ``fbar`` block whose material has a bulk modulus ``K`` carries one pressure
``p`` (MPa) per element in its state (``volume_pressure``, (E,), zero at the start), and adds
the energy ``V p ln Jbar`` of each element (``V = sum_q w_q``) to the material's
``K/2 (ln Jbar)^2``::

    f_ai += V p gbar_ai,    K_ab,ik += V p d2 ln Jbar (the d2 ln Jbar above)

The step driver (solver/newton.py) updates ``p <- p + K ln Jbar`` after a converged increment
and solves it again until every ``|Jbar - 1|`` is within the deck's tolerance, so that a
moderate ``K`` (a well-conditioned Newton) reaches the volume constraint of a large one.

Materials are evaluated at ``Fbar`` (so they see the modified gradient); ``det_f_min`` reports
``min_q J_q`` per element, and an element with ``det_f_min <= 0`` returns NaN in ``ke``/``fe``:
the Newton driver must cut the step back. On the array path elements are processed in chunks
so that the ``(P,3,3,3,3)`` material tangents stay small. Total Lagrangian: the reference gradients
``G`` (E,8,8,3) and weights ``w_q det J0`` (E,8) are computed once per block
(:func:`reference_setup`, 1.5 kB per element) and read by every evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from myomesh.errors import SolverError
from myomesh.hex8_reference import DN_GAUSS, GAUSS_WEIGHTS
from myomesh.solver.kinematics import cauchy_stress, deformation_at, gradients_at, inv3
from myomesh.solver.materials.base import Material, PointContext, field_values
from myomesh.solver.materials.elastic import NEO_HOOKEAN
from myomesh.solver.materials.elastic import elastic_point_tangent as _point_tangent

# the elastic point law inlined into the kernels (numba IR inlining; a call per Gauss point
# cost ~15 % of the standard kernel: arrays passed as structs, no optimisation across it).
# numba's on-disk cache keys on this file only: after editing solver/materials/elastic.py or
# solver/kinematics.py, delete solver/elements/__pycache__ (or touch this file).
elastic_point_tangent = njit(fastmath=False, inline="always")(_point_tangent.py_func)

VOIGT_I = np.array([0, 1, 2, 0, 1, 0])   # Voigt order 00, 11, 22, 01, 12, 02
VOIGT_J = np.array([0, 1, 2, 1, 2, 2])
CHUNK = 4096                              # elements per material call
PAIR_CHUNK = 128                          # elements per kernel call: (128,36,3,3) pairs, 330 kB
THREAD_BLOCK = 64                         # elements per buffer set inside the kernels
NO_POINTS_S = np.empty((0, 8, 3, 3))      # S, D arguments of a kernel that evaluates a point law
NO_POINTS_D = np.empty((0, 8, 3, 3, 3, 3))
PRESSURE = "volume_pressure"              # state key of an fbar block's multipliers p (E,) MPa


@dataclass
class BlockEval:
    """One block's element matrices: ``ke`` (E,n,n), internal force ``fe`` (E,n) N, trial
    ``state`` dict, ``det_f_min`` (E,) smallest det F of each element."""

    ke: np.ndarray
    fe: np.ndarray
    state: dict
    det_f_min: np.ndarray


@njit(cache=True, fastmath=False, inline="always")
def _gather(u, cells, e, ue):
    for a in range(8):
        n = cells[e, a]
        for i in range(3):
            ue[a, i] = u[n, i]


@njit(cache=True, fastmath=False, inline="always")
def _point_kinematics(G, w, ue, fbar, Fq, Jq):
    """``Fq`` (8,3,3) q i J and ``Jq`` (8,) det F at the 8 Gauss points of one element from its
    reference gradients ``G`` (8,8,3) q a J and weights ``w`` (8,) mm^3. Returns ``Jbar`` (the
    mean dilatation; 1.0 for standard)."""
    vol = 0.0
    wJ = 0.0
    for q in range(8):
        Jq[q] = deformation_at(ue, G[q], Fq[q])
        vol += w[q]
        wJ += w[q] * Jq[q]
    return wJ / vol if fbar else 1.0


@njit(cache=True, fastmath=False, parallel=True)
def reference_setup(X, cells, G, W):
    """Total-Lagrangian constants, once per block: reference gradients ``G`` (E,8,8,3) e q a J
    1/mm and Gauss weights times det J0 ``W`` (E,8) e q mm^3 of the elements ``cells`` (E,8)."""
    for e in prange(cells.shape[0]):
        Xe = np.empty((8, 3))                                              # (8,3) a i
        for a in range(8):
            for i in range(3):
                Xe[a, i] = X[cells[e, a], i]
        for q in range(8):
            W[e, q] = GAUSS_WEIGHTS[q] * gradients_at(Xe, DN_GAUSS[q], G[e, q])


@njit(cache=True, fastmath=False, parallel=True)
def modified_gradients(G, W, u, cells, e0, fbar, Fb, det_min):
    """Fbar at the Gauss points of elements ``e0 .. e0 + len(Fb)`` from the reference gradients
    ``G`` (E,8,8,3) and weights ``W`` (E,8): ``Fb`` (c,8,3,3) and ``det_min`` (c,) are written."""
    for blk in prange((Fb.shape[0] + THREAD_BLOCK - 1) // THREAD_BLOCK):
        ue = np.empty((8, 3))                                              # (8,3) a i
        Fq = np.empty((8, 3, 3))                                           # (8,3,3) q i J
        Jq = np.empty(8)                                                   # (8,) q
        for c in range(blk * THREAD_BLOCK, min(Fb.shape[0], (blk + 1) * THREAD_BLOCK)):
            _gather(u, cells, e0 + c, ue)
            Jbar = _point_kinematics(G[e0 + c], W[e0 + c], ue, fbar, Fq, Jq)
            dmin = np.inf
            for q in range(8):
                dmin = min(dmin, Jq[q])
                theta = np.cbrt(Jbar / Jq[q]) if fbar else 1.0
                for i in range(3):
                    for I in range(3):
                        Fb[c, q, i, I] = theta * Fq[q, i, I]
            det_min[c] = dmin


@njit(cache=True, fastmath={"contract"}, inline="always")
def _first_elasticity(Fb, Sq, Dq, Y, A):
    """``A`` (9,9) iJ kL ``= Fbar_iI D_IJKL Fbar_kK + delta_ik S_JL`` from ``Fb`` (3,3),
    ``Sq`` (3,3), ``Dq`` (3,3,3,3); ``Y`` (3,3,3,3) i J K L is scratch. The symmetries of D
    are used: ``Y = Fbar D`` on K <= L only (minor), and the upper triangle of A, mirrored
    (major)."""
    for i in range(3):
        for J_ in range(3):
            for K in range(3):
                for L in range(K, 3):
                    v = Fb[i, 0] * Dq[0, J_, K, L] + Fb[i, 1] * Dq[1, J_, K, L] + Fb[i, 2] * Dq[2, J_, K, L]
                    Y[i, J_, K, L] = v
                    Y[i, J_, L, K] = v
    for r in range(9):
        i, J_ = r // 3, r % 3
        for col in range(r, 9):
            kk, L = col // 3, col % 3
            v = Fb[kk, 0] * Y[i, J_, 0, L] + Fb[kk, 1] * Y[i, J_, 1, L] + Fb[kk, 2] * Y[i, J_, 2, L]
            if i == kk:
                v += Sq[J_, L]
            A[r, col] = v
            A[col, r] = v


@njit(cache=True, fastmath={"contract"}, inline="always")
def _effective_tensor(A, t2w, H, Z, bet):
    """F-bar's ``At_iJkL = t2w A_iJkL + H_iJ Z_kL + Z_iJ H_kL + bet H_kJ H_iL`` (9,9) in place,
    from ``H``, ``Z`` (3,3). Row by row with the row's factors in scalars (stores to ``A``
    force reloads of anything read from memory: numba's arrays may alias)."""
    for i in range(3):
        for J in range(3):
            r = 3 * i + J
            hr, zr = H[i, J], Z[i, J]
            b0, b1, b2 = bet * H[0, J], bet * H[1, J], bet * H[2, J]
            for L in range(3):
                hl = H[i, L]
                A[r, L] = t2w * A[r, L] + hr * Z[0, L] + zr * H[0, L] + b0 * hl
                A[r, 3 + L] = t2w * A[r, 3 + L] + hr * Z[1, L] + zr * H[1, L] + b1 * hl
                A[r, 6 + L] = t2w * A[r, 6 + L] + hr * Z[2, L] + zr * H[2, L] + b2 * hl


@njit(cache=True, fastmath=False, parallel=True)
def pressure_tangents(G, W, u, cells, e0, n_c, pressure, kp, fe):
    """The augmented Lagrangian's multiplier energy ``V p ln Jbar`` (module docstring) of
    elements ``e0 + c``, ``c < n_c``, added to their pair blocks ``kp[c]`` (36,3,3) p i k and
    forces ``fe[e0+c]`` (24,), from the reference gradients ``G`` (E,8,8,3), weights ``W``
    (E,8), ``u`` (n,3) mm and ``pressure`` (E,) MPa. With ``g_q,ai = G_qaJ F_q^-1_Ji``, the
    volume weights ``omega_q = W_q J_q / sum W J`` and ``gbar = sum_q omega_q g_q``:
    ``fe += V p gbar`` and ``K_(ai)(bk) += V p (N_(ai)(bk) - N_(ak)(bi) - gbar_ai gbar_bk)``,
    ``N_(ai)(bk) = sum_q omega_q g_q,ai g_q,bk`` (the pairs a <= b)."""
    for blk in prange((n_c + THREAD_BLOCK - 1) // THREAD_BLOCK):
        ue = np.empty((8, 3))                                              # (8,3) a i
        Fq = np.empty((8, 3, 3))                                           # (8,3,3) q i J
        Jq = np.empty(8)                                                   # (8,) q
        Fi = np.empty((3, 3))                                              # (3,3) J i
        g = np.empty((8, 8, 3))                                            # (8,8,3) q a i
        gbar = np.empty((8, 3))                                            # (8,3) a i
        omega = np.empty(8)                                                # (8,) q
        for c in range(blk * THREAD_BLOCK, min(n_c, (blk + 1) * THREAD_BLOCK)):
            e = e0 + c
            _gather(u, cells, e, ue)
            vol = 0.0
            wj = 0.0
            for q in range(8):
                Jq[q] = deformation_at(ue, G[e, q], Fq[q])
                inv3(Fq[q], Fi)
                for a in range(8):
                    for i in range(3):
                        g[q, a, i] = (G[e, q, a, 0] * Fi[0, i] + G[e, q, a, 1] * Fi[1, i]
                                      + G[e, q, a, 2] * Fi[2, i])
                omega[q] = W[e, q] * Jq[q]
                wj += omega[q]
                vol += W[e, q]
            for q in range(8):
                omega[q] /= wj
            vp = vol * pressure[e]
            for a in range(8):
                for i in range(3):
                    t = 0.0
                    for q in range(8):
                        t += omega[q] * g[q, a, i]
                    gbar[a, i] = t
                    fe[e, 3 * a + i] += vp * t
            p = 0
            for a in range(8):
                for b in range(a, 8):
                    for i in range(3):
                        for k in range(3):
                            n_ik = 0.0
                            n_ki = 0.0
                            for q in range(8):
                                n_ik += omega[q] * g[q, a, i] * g[q, b, k]
                                n_ki += omega[q] * g[q, a, k] * g[q, b, i]
                            kp[c, p, i, k] += vp * (n_ik - n_ki - gbar[a, i] * gbar[b, k])
                    p += 1


@njit(cache=True, fastmath={"contract"}, parallel=True)
def element_tangents(G, W, u, cells, e0, n_c, fbar, law, lam, mu, S, D, kp, fe, det_min):
    """Upper node-pair blocks ``kp[c]`` (36,3,3) p i k of the stiffness, internal force
    ``fe[e0+c]`` (24,) and ``det_min[e0+c]`` of elements ``e0 + c``, ``c < n_c``; pair ``p``
    runs over node ``a`` then ``b >= a`` and holds ``K_ab,ik`` (diagonal blocks exactly
    symmetric). The material response at Fbar is ``S`` (n_c,8,3,3),
    ``D`` (n_c,8,3,3,3,3) when ``law == 0``; otherwise the stateless point law ``law`` of
    :func:`solver.materials.elastic.elastic_point_tangent` (Lame ``lam``, ``mu`` MPa) gives S
    and the first elasticity tensor A here, at each Gauss point, and ``S``, ``D`` are not read.

    Each point adds ``K_ab,ik = G_aJ At_iJkL G_bL`` with one effective 9x9 tensor ``At``
    ("Kernel" in the module docstring, formed in place of A), contracted as ``U`` (6,72)
    (q J) (b i k) for two points, then ``K`` (8,8,3,3) a b i k over ``b >= a`` only
    (contiguous rows ``K[a, a:]``: AVX2 FMAs). F-bar's ``gbar`` terms are added once per
    element."""
    kpf = kp.reshape(kp.shape[0], 324)                                     # (c,324) p i k
    for blk in prange((n_c + THREAD_BLOCK - 1) // THREAD_BLOCK):
        ue = np.empty((8, 3))                                              # (8,3) a i
        Fq = np.empty((8, 3, 3))                                           # (8,3,3) q i J
        Jq = np.empty(8)                                                   # (8,) q
        H = np.empty((8, 3, 3))                                            # (8,3,3) q i J  F^-T
        Fi = np.empty((3, 3))                                              # (3,3) J i  F^-1
        Fbq = np.empty((8, 3, 3))                                          # (8,3,3) q i J
        Sp = np.empty((8, 3, 3))                                           # (8,3,3) q I J
        Ap = np.empty((8, 9, 9))                                           # (8,9,9) q iJ kL
        C = np.empty((3, 3))                                               # (3,3) scratch
        Ci = np.empty((3, 3))                                              # (3,3) scratch
        Pq = np.empty((8, 3, 3))                                           # (8,3,3) q i J  Pbar
        Mm = np.empty((3, 3))                                              # (3,3) i J  A:Fbar + P
        R = np.empty((3, 3))                                               # (3,3) i J
        Q = np.empty((3, 3))                                               # (3,3) i J
        Z = np.empty((3, 3))                                               # (3,3) i J
        Y = np.empty((3, 3, 3, 3))                                         # (3,3,3,3) i J K L
        U = np.empty((6, 72))                                              # (6,72) qJ (b,i,k)
        K = np.empty((8, 8, 3, 3))                                         # (8,8,3,3) a b i k
        Kf = K.reshape(8, 72)                                              # (8,72) a (b,i,k)
        th = np.ones(8)                                                    # (8,) q theta
        gbar = np.empty((3, 8))                                            # (3,8) i a
        V = np.empty((3, 8))                                               # (3,8) i a
        f = np.empty((8, 3))                                               # (8,3) a i
        s_q = np.empty(8)                                                  # (8,) q
        for c in range(blk * THREAD_BLOCK, min(n_c, (blk + 1) * THREAD_BLOCK)):
            e = e0 + c
            _gather(u, cells, e, ue)
            Ge = G[e]                                                      # (8,8,3) q a J
            wq = W[e]                                                      # (8,) q
            Jbar = _point_kinematics(Ge, wq, ue, fbar, Fq, Jq)
            dmin = np.inf
            for q in range(8):
                # Fbar, S and A = Fbar D Fbar + I S at every point first
                dmin = min(dmin, Jq[q])
                if fbar:
                    th[q] = np.cbrt(Jbar / Jq[q])
                for i in range(3):
                    for I in range(3):
                        Fbq[q, i, I] = th[q] * Fq[q, i, I]
                if law == 0:
                    Sp[q] = S[c, q]
                    _first_elasticity(Fbq[q], S[c, q], D[c, q], Y, Ap[q])
                else:
                    elastic_point_tangent(law, lam, mu, Fbq[q], Sp[q], Ap[q], C, Ci)
                for i in range(3):
                    for J_ in range(3):
                        Pq[q, i, J_] = (Fbq[q, i, 0] * Sp[q, 0, J_] + Fbq[q, i, 1] * Sp[q, 1, J_]
                                        + Fbq[q, i, 2] * Sp[q, 2, J_])
            det_min[e] = dmin
            f[:] = 0.0
            S3 = 0.0
            C0 = 0.0
            wJ_sum = 0.0
            if fbar:
                # F^-T per point, gbar = sum_q omega_q g_q, s_q = Fbar:Pbar, S3 = sum w s / 3
                V[:] = 0.0
                gbar[:] = 0.0
                for q in range(8):
                    wJ_sum += wq[q] * Jq[q]
                for q in range(8):
                    inv3(Fq[q], Fi)
                    acc = 0.0
                    for i in range(3):
                        for J_ in range(3):
                            H[q, i, J_] = Fi[J_, i]
                            acc += Fbq[q, i, J_] * Pq[q, i, J_]
                    s_q[q] = acc
                    S3 += wq[q] * s_q[q] / 3.0
                    om = wq[q] * Jq[q] / wJ_sum
                    for i in range(3):
                        h0, h1, h2 = H[q, i, 0], H[q, i, 1], H[q, i, 2]
                        for a in range(8):
                            gbar[i, a] += om * (Ge[q, a, 0] * h0 + Ge[q, a, 1] * h1 + Ge[q, a, 2] * h2)
            for q in range(8):
                Gp = Ge[q]                                                 # (8,3) a J
                w = wq[q]
                theta = th[q]
                Fb = Fbq[q]                                                # (3,3) i J
                A = Ap[q]                                                  # (9,9) iJ kL
                P = Pq[q]                                                  # (3,3) i J  Pbar = Fbar S
                t2w = theta * theta * w
                if fbar:
                    s = s_q[q]
                    cb = 0.0
                    f0, f1, f2 = Fb[0, 0], Fb[0, 1], Fb[0, 2]
                    f3, f4, f5 = Fb[1, 0], Fb[1, 1], Fb[1, 2]
                    f6, f7, f8 = Fb[2, 0], Fb[2, 1], Fb[2, 2]
                    for i in range(3):
                        for J_ in range(3):
                            Ar = A[3 * i + J_]                             # (9,) kL
                            acc = (Ar[0] * f0 + Ar[1] * f1 + Ar[2] * f2 + Ar[3] * f3 + Ar[4] * f4
                                   + Ar[5] * f5 + Ar[6] * f6 + Ar[7] * f7 + Ar[8] * f8)
                            Mm[i, J_] = acc + P[i, J_]
                            cb += Fb[i, J_] * acc
                    tw = theta * w
                    hh = (cb + s) * w
                    C0 += hh
                    omega = w * Jq[q] / wJ_sum
                    cm = -tw / 3.0
                    gam = hh / 9.0 + S3 * omega
                    bet = w * s / 3.0 - S3 * omega
                    Hq = H[q]                                              # (3,3) i J
                    for i in range(3):
                        for J_ in range(3):
                            Z[i, J_] = cm * Mm[i, J_] + 0.5 * gam * Hq[i, J_]
                    # At = t2w A + cm (H (x) Mm + Mm (x) H) + gam H (x) H + bet H_kJ H_iL
                    _effective_tensor(A, t2w, Hq, Z, bet)
                    gs = 1.0
                    for i in range(3):
                        for J_ in range(3):
                            R[i, J_] = tw * P[i, J_] - w * s / 3.0 * Hq[i, J_]
                            Q[i, J_] = tw / 3.0 * Mm[i, J_] - hh / 9.0 * Hq[i, J_]
                    for i in range(3):
                        q0, q1, q2 = Q[i, 0], Q[i, 1], Q[i, 2]
                        for a in range(8):
                            V[i, a] += Gp[a, 0] * q0 + Gp[a, 1] * q1 + Gp[a, 2] * q2
                else:
                    gs = t2w                                               # At = t2w A
                    for i in range(3):
                        for J_ in range(3):
                            R[i, J_] = w * P[i, J_]
                for i in range(3):
                    r0, r1, r2 = R[i, 0], R[i, 1], R[i, 2]
                    for a in range(8):
                        f[a, i] += Gp[a, 0] * r0 + Gp[a, 1] * r1 + Gp[a, 2] * r2
                # U_J(b,ik) = gs A_iJkL G_bL of points q - 1, q; then K_a(b,ik) += G_aJ U_J(b,ik)
                # for b >= a, both points in one pass
                o = 3 * (q % 2)
                for J_ in range(3):
                    for b in range(8):
                        g0, g1, g2 = gs * Gp[b, 0], gs * Gp[b, 1], gs * Gp[b, 2]
                        for i in range(3):
                            for kk in range(3):
                                U[o + J_, 9 * b + 3 * i + kk] = (A[3 * i + J_, 3 * kk] * g0
                                                                 + A[3 * i + J_, 3 * kk + 1] * g1
                                                                 + A[3 * i + J_, 3 * kk + 2] * g2)
                if q % 2 == 0:
                    continue
                Go = Ge[q - 1]                                             # (8,3) a J
                for a in range(8):
                    g0, g1, g2 = Go[a, 0], Go[a, 1], Go[a, 2]
                    h0, h1, h2 = Gp[a, 0], Gp[a, 1], Gp[a, 2]
                    if q == 1:   # the first pair sets K (K_ab is only ever read for b >= a)
                        for r in range(9 * a, 72):
                            Kf[a, r] = (g0 * U[0, r] + g1 * U[1, r] + g2 * U[2, r]
                                        + h0 * U[3, r] + h1 * U[4, r] + h2 * U[5, r])
                    else:
                        for r in range(9 * a, 72):
                            Kf[a, r] = (Kf[a, r] + g0 * U[0, r] + g1 * U[1, r] + g2 * U[2, r]
                                        + h0 * U[3, r] + h1 * U[4, r] + h2 * U[5, r])
            if fbar:
                # gbar (x) V + V (x) gbar + (sum_q hh / 9 - S3) gbar (x) gbar, and S3 gbar in f
                kap = C0 / 9.0 - S3
                for a in range(8):
                    for i in range(3):
                        ga = gbar[i, a]
                        va = V[i, a]
                        f[a, i] += S3 * ga
                        for b in range(a, 8):
                            for kk in range(3):
                                K[a, b, i, kk] += (ga * (V[kk, b] + kap * gbar[kk, b])
                                                   + va * gbar[kk, b])
            for a in range(8):
                for i in range(3):
                    fe[e, 3 * a + i] = f[a, i]
            p = 0
            for a in range(8):
                # pairs (a, a..7) are K[a, a:] contiguous; the diagonal block's upper triangle
                # is set from its lower one (exactly symmetric)
                for r in range(9 * a, 72):
                    kpf[c, p + r - 9 * a] = Kf[a, r]
                kpf[c, p + 1] = Kf[a, 9 * a + 3]
                kpf[c, p + 2] = Kf[a, 9 * a + 6]
                kpf[c, p + 5] = Kf[a, 9 * a + 7]
                p += 72 - 9 * a


@njit(cache=True, fastmath=False)
def pairs_to_dense(kp, e0, n_c, ke):
    """``ke[e0+c]`` (24,24) from the upper node-pair blocks ``kp[c]`` (36,3,3), ``c < n_c``,
    mirrored (exactly symmetric)."""
    for c in range(n_c):
        p = 0
        for a in range(8):
            for b in range(a, 8):
                for i in range(3):
                    for k in range(3):
                        v = kp[c, p, i, k]
                        ke[e0 + c, 3 * a + i, 3 * b + k] = v
                        ke[e0 + c, 3 * b + k, 3 * a + i] = v
                p += 1


def element_buffers(n_el: int, n_dof: int, out) -> tuple[np.ndarray, np.ndarray]:
    """``out`` checked for shape (E,n,n), (E,n), or fresh buffers of those shapes."""
    if out is None:
        return np.empty((n_el, n_dof, n_dof)), np.empty((n_el, n_dof))
    ke, fe = out
    if ke.shape != (n_el, n_dof, n_dof) or fe.shape != (n_el, n_dof):
        raise SolverError(f"element buffers have shapes {ke.shape}, {fe.shape}; expected "
                          f"({n_el}, {n_dof}, {n_dof}), ({n_el}, {n_dof})")
    return ke, fe


def material_fractions(material: Material, fractions: np.ndarray,
                       names: tuple[str, ...] | None) -> np.ndarray | None:
    """Mesh fractions (E,K) as columns of ``material.type_names`` (E,M); None if the material
    has no fibre types (the fractions do not concern it)."""
    wanted = getattr(material, "type_names", None)
    if wanted is None:
        return None
    if names is None:
        if fractions.shape[1] != len(wanted):
            raise SolverError(f"material {material.name!r} has fibre types {wanted} but the "
                              f"elements carry {fractions.shape[1]} fraction columns")
        return fractions
    missing = [n for n in wanted if n not in names]
    if missing:
        raise SolverError(f"material {material.name!r}: fibre type {missing[0]!r} has no "
                          f"fractions in the mesh (mesh types: {', '.join(names) or 'none'})")
    return np.ascontiguousarray(fractions[:, [list(names).index(n) for n in wanted]])


def _per_point(values: np.ndarray | None, e0: int, e1: int) -> np.ndarray | None:
    """Per-element rows ``values[e0:e1]`` (c,...) repeated to the 8 Gauss points (8c,...)."""
    return None if values is None else np.repeat(values[e0:e1], 8, axis=0)


class Hex8Block:
    """A block of hexahedra sharing one solid material.

    ``X`` (n,3) all model nodes mm; ``cells`` (E,8) VTK order; ``fibre`` (E,3) reference fibre
    direction (normalised here; ignored by a material without fibres, e.g. bone);
    ``fractions`` (E,M) fibre-type fractions whose columns are named by ``fibre_types`` (the
    mesh's ``fibre_types``): they are reordered to the material's fibre types, and a type the material has but the mesh lacks is an error. Without names the
    columns must already be in the material's order. ``fields`` name -> (E,) the mesh cell
    data of the material's parameters given as ``mesh`` (e.g. ``prestretch``), each element's
    value at its 8 Gauss points (other names are ignored).
    ``dofs`` (E,24) global dof ids ``3 * node + component``.
    """

    def __init__(self, X: np.ndarray, cells: np.ndarray, material: Material, *,
                 fibre: np.ndarray | None = None, fractions: np.ndarray | None = None,
                 formulation: str = "fbar", fibre_types: tuple[str, ...] | None = None,
                 fields: dict[str, np.ndarray] | None = None):
        if material.kind != "solid":
            raise SolverError(f"material {material.name!r} is a {material.kind} material; "
                              "hexahedra need a solid material")
        if formulation not in ("fbar", "standard"):
            raise SolverError(f"unknown hex8 formulation {formulation!r} (fbar, standard)")
        self.X = np.ascontiguousarray(X, dtype=np.float64)                # (n,3)
        self.cells = np.ascontiguousarray(cells, dtype=np.int64).reshape(-1, 8)  # (E,8)
        self.material = material
        self.fbar = formulation == "fbar"
        self.formulation = formulation
        # the per-point volume term of a stabilised F-bar material (module docstring)
        self.stabilisation = float(getattr(material, "volume_stabilisation", 0.0)) \
            if self.fbar else 0.0
        # the penalty of the augmented-Lagrangian update p <- p + K ln Jbar (module docstring)
        self.bulk = float(getattr(material, "bulk", 0.0)) if self.fbar else 0.0
        n_el = len(self.cells)
        self.dofs = (3 * self.cells[:, :, None] + np.arange(3)).reshape(n_el, 24)  # (E,24)
        self.fibre = None
        needs_fibre = getattr(material, "needs_fibre", False)
        if fibre is not None and needs_fibre:   # an isotropic material ignores the field
            fibre = np.asarray(fibre, dtype=np.float64).reshape(n_el, 3)   # (E,3)
            norm = np.linalg.norm(fibre, axis=1)                           # (E,)
            if not np.all(norm > 0):
                raise SolverError(f"hex {int(np.argmin(norm))} has a zero fibre direction")
            self.fibre = fibre / norm[:, None]
        if needs_fibre and self.fibre is None:
            raise SolverError(f"material {material.name!r} needs a fibre direction per element "
                              "(mesh cell data 'fibre')")
        self.fractions = None if fractions is None else \
            material_fractions(material, np.asarray(fractions, dtype=np.float64).reshape(n_el, -1),
                               fibre_types)                                # (E,M)
        self.fields = field_values(material, fields, n_el)                 # name -> (E,)
        self.G = np.empty((n_el, 8, 8, 3))                                 # (E,8,8,3) e q a J
        self.W = np.empty((n_el, 8))                                       # (E,8) e q
        reference_setup(self.X, self.cells, self.G, self.W)
        self._check_reference()

    def _check_reference(self) -> None:
        if self.W.size and not self.W.min() > 0:
            bad = int(np.argmin(self.W.min(axis=1)))
            raise SolverError(f"hex {bad} is inverted or has a wrong node order "
                              "(non-positive Jacobian at a Gauss point)")

    @property
    def n_elements(self) -> int:
        return len(self.cells)

    @property
    def n_types(self) -> int:
        return 0 if self.fractions is None else self.fractions.shape[1]

    def initial_state(self) -> dict[str, np.ndarray]:
        """Material history at t = 0, arrays shaped (E, 8, ...)."""
        state = self.material.initial_state(8 * self.n_elements, self.n_types,
                                            self._context(0, self.n_elements, 0.0, 0.0))
        state = {k: v.reshape(self.n_elements, 8, *v.shape[1:]) for k, v in state.items()}
        if self.bulk:
            state[PRESSURE] = np.zeros(self.n_elements)                    # (E,) MPa
        return state

    def augment(self, u: np.ndarray, state: dict) -> tuple[dict, float]:
        """The augmented-Lagrangian update of the element pressures at a converged ``u``
        (n,3) mm: ``{PRESSURE: p + K ln Jbar}`` (E,) MPa and ``max |Jbar - 1|`` over the
        elements before the update (``({}, 0.0)`` for a block without multipliers)."""
        if PRESSURE not in state:
            return {}, 0.0
        jbar = self.volume_ratios(u)["volume_ratio"]                       # (E,)
        return ({PRESSURE: state[PRESSURE] + self.bulk * np.log(jbar)},
                float(np.abs(jbar - 1.0).max(initial=0.0)))

    def _gradients(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Fb = np.empty((self.n_elements, 8, 3, 3))                          # (E,8,3,3)
        det_min = np.empty(self.n_elements)                                # (E,)
        modified_gradients(self.G, self.W, np.ascontiguousarray(u, dtype=np.float64), self.cells, 0,
                           self.fbar, Fb, det_min)
        return Fb, det_min

    def volume_ratios(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Volume change of each element at displacement ``u`` (n,3) mm, three (E,) fields:
        ``volume_ratio`` ``v / V`` (the mean dilatation Jbar, which is ``det Fbar``, the volume
        ratio the material sees at every Gauss point under ``fbar``), ``volume_ratio_min`` and
        ``volume_ratio_max``, the smallest and largest ``J = det F`` of the displacement field
        at the element's 8 Gauss points."""
        F = np.empty((self.n_elements, 8, 3, 3))                           # (E,8,3,3)
        det_min = np.empty(self.n_elements)                                # (E,)
        modified_gradients(self.G, self.W, np.ascontiguousarray(u, dtype=np.float64), self.cells,
                           0, False, F, det_min)
        J = np.linalg.det(F)                                               # (E,8)
        return {"volume_ratio": (self.W * J).sum(axis=1) / self.W.sum(axis=1),
                "volume_ratio_min": J.min(axis=1), "volume_ratio_max": J.max(axis=1)}

    def _context(self, e0: int, e1: int, dt: float, activation: float) -> PointContext:
        return PointContext(dt=dt, activation=np.full(8 * (e1 - e0), float(activation)),
                            fibre=_per_point(self.fibre, e0, e1),
                            fractions=_per_point(self.fractions, e0, e1),
                            field={k: _per_point(v, e0, e1) for k, v in self.fields.items()})

    def evaluate(self, u: np.ndarray, state_committed: dict, dt: float, activation: float,
                 out: tuple[np.ndarray, np.ndarray] | None = None) -> BlockEval:
        """Tangent and internal force at displacement ``u`` (n,3) mm from the committed state.

        ``dt`` s is the step size, ``activation`` in [0, 1] at the end of the step. Returns a
        :class:`BlockEval`; ``state_committed`` is not modified. ``out = (ke, fe)`` are
        optional preallocated (E,24,24), (E,24) buffers to write into.
        """
        ke, fe = element_buffers(self.n_elements, 24, out)                 # (E,24,24), (E,24)
        det_min = np.empty(self.n_elements)                                # (E,)
        trial: dict = {}
        for e0, e1, kp in self.pair_chunks(u, state_committed, dt, activation, fe, det_min,
                                           trial):
            pairs_to_dense(kp, e0, e1 - e0, ke)
        return BlockEval(ke, fe, trial, det_min)

    def pair_chunks(self, u: np.ndarray, state_committed: dict, dt: float, activation: float,
                    fe: np.ndarray, det_min: np.ndarray, trial: dict):
        """The tangent in cache-sized pieces: yields ``(e0, e1, kp)`` with the upper node-pair
        blocks ``kp[:e1 - e0]`` (c,36,3,3) of elements ``e0 .. e1`` (pairs a <= b, a-major;
        the buffer is reused by the next piece). Fills ``fe`` (E,24) N,
        ``det_min`` (E,) and ``trial`` (the trial state, arrays (E,8,...)) as it goes; the
        assembler scatters each piece while it is in cache, so ``ke`` never goes through memory.
        """
        pressure = state_committed.get(PRESSURE)                           # (E,) or None
        material_state = {k: v for k, v in state_committed.items() if k != PRESSURE}
        pieces = self._pair_chunks(u, material_state, dt, activation, fe, det_min, trial)
        if pressure is not None:
            trial[PRESSURE] = pressure.copy()
            if not pressure.any():
                pressure = None
        if not self.stabilisation and pressure is None:
            yield from pieces
            return
        u = np.ascontiguousarray(u, dtype=np.float64)                      # (n,3)
        kp_s = np.empty((min(PAIR_CHUNK, self.n_elements), 36, 3, 3))      # (c,36,3,3)
        fe_s = np.empty_like(fe)                                           # (E,24)
        det_s = np.empty_like(det_min)                                     # (E,)
        for e0, e1, kp in pieces:
            if self.stabilisation:
                # + k_s/2 (ln J_q)^2 at each Gauss point: the standard kernel with the
                # neo-Hookean point law at mu = 0, lambda = k_s
                element_tangents(self.G, self.W, u, self.cells, e0, e1 - e0, False,
                                 NEO_HOOKEAN, self.stabilisation, 0.0, NO_POINTS_S,
                                 NO_POINTS_D, kp_s, fe_s, det_s)
                kp[:e1 - e0] += kp_s[:e1 - e0]
                fe[e0:e1] += fe_s[e0:e1]
            if pressure is not None:
                pressure_tangents(self.G, self.W, u, self.cells, e0, e1 - e0, pressure, kp, fe)
            yield e0, e1, kp

    def _pair_chunks(self, u, state_committed, dt, activation, fe, det_min, trial):
        """:meth:`pair_chunks` of the material at Fbar alone."""
        u = np.ascontiguousarray(u, dtype=np.float64)                      # (n,3)
        n_el = self.n_elements
        kp = np.empty((min(PAIR_CHUNK, n_el), 36, 3, 3))                   # (c,36,3,3)
        law = getattr(self.material, "point_law", 0)
        if law and not state_committed:
            # a stateless point law: evaluated inside the kernel, D never leaves the core
            lam, mu = self.material.point_params
            for e0 in range(0, n_el, PAIR_CHUNK):
                e1 = min(e0 + PAIR_CHUNK, n_el)
                element_tangents(self.G, self.W, u, self.cells, e0, e1 - e0, self.fbar, law,
                                 lam, mu, NO_POINTS_S, NO_POINTS_D, kp, fe, det_min)
                yield e0, e1, kp
            return
        trial.update({k: np.empty_like(v) for k, v in state_committed.items()})
        for m0 in range(0, n_el, CHUNK):
            m1 = min(m0 + CHUNK, n_el)
            Fb = np.empty((m1 - m0, 8, 3, 3))                              # (m,8,3,3)
            modified_gradients(self.G, self.W, u, self.cells, m0, self.fbar, Fb, det_min[m0:m1])
            chunk_state = {k: v[m0:m1].reshape(8 * (m1 - m0), *v.shape[2:])
                           for k, v in state_committed.items()}
            S, D, new = self.material.evaluate(Fb.reshape(-1, 3, 3), chunk_state,
                                               self._context(m0, m1, dt, activation))
            for k, v in new.items():
                trial[k][m0:m1] = v.reshape(m1 - m0, 8, *v.shape[1:])
            S = np.ascontiguousarray(S).reshape(m1 - m0, 8, 3, 3)          # (m,8,3,3)
            D = np.ascontiguousarray(D).reshape(m1 - m0, 8, 3, 3, 3, 3)    # (m,8,3,3,3,3)
            for e0 in range(m0, m1, PAIR_CHUNK):
                e1 = min(e0 + PAIR_CHUNK, m1)
                element_tangents(self.G, self.W, u, self.cells, e0, e1 - e0, self.fbar, 0, 0.0,
                                 0.0, S[e0 - m0:e1 - m0], D[e0 - m0:e1 - m0], kp, fe, det_min)
                yield e0, e1, kp

    def outputs(self, u: np.ndarray, state: dict) -> dict[str, np.ndarray]:
        """Cell fields for results (means over the 8 Gauss points).

        ``cauchy`` (E,3,3) MPa; ``fibre_stretch`` (E,) ``sqrt(a0.Cbar.a0)`` (NaN without a
        fibre field); ``active_stress`` (E,) MPa nominal, phi-weighted fibre stress of a muscle
        (0 for passive materials); the volume ratios of :meth:`volume_ratios`; plus the
        material's own point outputs (e.g. ``series_stress:<type>``).
        """
        Fb, _ = self._gradients(u)                                         # (E,8,3,3)
        n_el = self.n_elements
        pts = Fb.reshape(-1, 3, 3)                                         # (P,3,3)
        ctx = self._context(0, n_el, 0.0, 0.0)
        flat = {k: v.reshape(8 * n_el, *v.shape[2:]) for k, v in state.items()
                if k != PRESSURE}
        S = self.material.stress(pts, flat, ctx)                           # (P,3,3)
        out = {"cauchy": cauchy_stress(pts, S).reshape(n_el, 8, 3, 3).mean(axis=1)}
        out.update(self.volume_ratios(u))
        if ctx.fibre is not None:
            a0 = ctx.fibre                                                 # (P,3)
            Fa = np.einsum("piJ,pJ->pi", pts, a0)                          # (P,3)
            out["fibre_stretch"] = np.linalg.norm(Fa, axis=1).reshape(n_el, 8).mean(axis=1)
        else:
            out["fibre_stretch"] = np.full(n_el, np.nan)
        point = self.material.point_outputs(pts, flat, ctx)
        out["active_stress"] = np.zeros(n_el)
        for k, v in point.items():
            out[k] = v.reshape(n_el, 8).mean(axis=1)
        return out
