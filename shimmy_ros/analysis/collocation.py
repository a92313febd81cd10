"""Periodic orbits of smooth ODE models by orthogonal collocation (the discretisation of AUTO-07p).

Why this method: collocation at Gauss points on piecewise polynomials (Doedel's scheme, used by
AUTO-07p, MatCont and DDE-BIFTOOL) converges to stable and unstable orbits alike, at order 2m in the
mesh points for m collocation points, and its Jacobian is sparse and cheap, so a branch costs a few
sparse LU factorisations per point instead of repeated integrations. The Floquet multipliers follow
from the same Jacobian blocks by condensation (interval transfer matrices), as in AUTO. The Python
packages that do this need a Fortran build (AUTO wrappers) or do not continue folds of cycles
(bice, pycont-lite; see the reference notes in docs), hence this module: plain numpy/scipy, with the
right-hand side taken from the model's own elementwise kernel (``Model.rhs``), evaluated over all
collocation points at once.

Unknowns: the orbit on the normalised time tau in [0, 1] (``u' = T f(u, p)``), as node values of a
degree-m polynomial on each of ``ntst`` uniform mesh intervals (m + 1 equidistant nodes, the end
nodes shared), the period T and the continued parameter(s). Equations: collocation at the m Gauss
points of every interval, periodicity u(0) = u(1), and the integral phase condition
int <u, u_ref'> dtau = 0 against a reference orbit (the previous one on a branch).

Derivatives: the state Jacobian of f by central differences over an ensemble of perturbed states
(one vectorised call), the parameter derivative by central differences of the rebuilt model.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.polynomial import legendre

from shimmy_ros.models import Model

__all__ = ["CollocationMesh", "OrbitSystem"]

_FD_STATE = 1e-6  # relative step of the state Jacobian (central differences: error ~ 1e-12 relative)


class CollocationMesh:
    """Mesh of ``ntst`` intervals (uniform unless ``edges`` are given) with ``ncol`` Gauss points each."""

    def __init__(self, ntst: int = 60, ncol: int = 4, edges: np.ndarray | None = None):
        """Build the mesh on tau in [0, 1]."""
        if ntst < 2 or not 2 <= ncol <= 7:
            raise ValueError("a collocation mesh needs ntst >= 2 intervals and 2 <= ncol <= 7 points")
        self.ntst, self.ncol = int(ntst), int(ncol)
        self.edges = np.linspace(0.0, 1.0, self.ntst + 1) if edges is None else np.asarray(edges, dtype=float)
        self.h = np.diff(self.edges)

    @cached_property
    def gauss(self) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Legendre points and weights on [0, 1] (weights sum to 1)."""
        z, w = legendre.leggauss(self.ncol)
        return 0.5 * (z + 1.0), 0.5 * w

    @cached_property
    def local_nodes(self) -> np.ndarray:
        """The ncol + 1 equidistant interpolation nodes of an interval, on [0, 1]."""
        return np.linspace(0.0, 1.0, self.ncol + 1)

    def basis(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lagrange basis values and s-derivatives at local points ``s``: shapes (len(s), ncol + 1)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        nodes = self.local_nodes
        m = nodes.size
        values = np.ones((s.size, m))
        derivs = np.zeros((s.size, m))
        for k in range(m):
            others = [j for j in range(m) if j != k]
            denom = np.prod(nodes[k] - nodes[others])
            factors = s[:, None] - nodes[others][None, :]
            values[:, k] = np.prod(factors, axis=1) / denom
            for drop in range(len(others)):
                keep = [j for j in range(len(others)) if j != drop]
                derivs[:, k] += np.prod(factors[:, keep], axis=1) / denom
        return values, derivs

    @cached_property
    def colloc_basis(self) -> tuple[np.ndarray, np.ndarray]:
        """Basis values L (ncol, ncol + 1) and local derivatives Ds at the Gauss points."""
        return self.basis(self.gauss[0])

    @property
    def n_nodes(self) -> int:
        """Nodes of the whole mesh (shared interval ends counted once, tau = 0 and 1 both kept)."""
        return self.ntst * self.ncol + 1

    @cached_property
    def tau(self) -> np.ndarray:
        """Normalised time of every node."""
        inner = (self.edges[:-1, None] + self.h[:, None] * self.local_nodes[None, :-1]).ravel()
        return np.concatenate([inner, [1.0]])

    @cached_property
    def node_weights(self) -> np.ndarray:
        """Quadrature weights of the nodes: int a(tau) dtau = sum w_k a_k for the piecewise polynomial."""
        lb, _ = self.colloc_basis
        per_interval = self.h[:, None] * (self.gauss[1] @ lb)[None, :]  # Newton-Cotes weights times h
        w = np.zeros(self.n_nodes)
        for k in range(self.ncol + 1):
            w[k : k + self.ncol * self.ntst : self.ncol] += per_interval[:, k]
        return w

    def intervals(self, u: np.ndarray) -> np.ndarray:
        """View node values (n_nodes, n) as per-interval blocks (ntst, ncol + 1, n)."""
        idx = np.arange(self.ntst)[:, None] * self.ncol + np.arange(self.ncol + 1)[None, :]
        return u[idx]

    def dense(self, u: np.ndarray, per_interval: int = 12) -> np.ndarray:
        """Evaluate the piecewise polynomial at ``per_interval`` points of every interval (plus tau = 1)."""
        s = np.arange(per_interval) / per_interval
        values, _ = self.basis(s)
        blocks = self.intervals(u)  # (ntst, m+1, n)
        inner = np.einsum("sk,jkn->jsn", values, blocks).reshape(-1, u.shape[1])
        return np.vstack([inner, u[-1:]])

    def evaluate(self, u: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Evaluate the piecewise polynomial with node values ``u`` at normalised times in [0, 1]."""
        times = np.clip(np.asarray(times, dtype=float), 0.0, 1.0)
        j = np.clip(np.searchsorted(self.edges, times, side="right") - 1, 0, self.ntst - 1)
        s = (times - self.edges[j]) / self.h[j]
        values, _ = self.basis(s)
        blocks = self.intervals(u)[j]  # (len(times), m+1, n)
        return np.einsum("tk,tkn->tn", values, blocks)

    def adapted(self, u: np.ndarray, scales: np.ndarray) -> CollocationMesh:
        """Return a mesh of the same sizes equidistributing |u^(m+1)|^(1/(m+1)) (AUTO-07p's mesh criterion).

        u^(m) per interval is the m-th difference of its equidistant nodes; u^(m+1) the change of
        that between neighbouring intervals (periodic). A floor keeps quiet stretches resolved.
        """
        m = self.ncol
        blocks = self.intervals(u) / scales[None, None, :]
        dm = np.diff(blocks, n=m, axis=1)[:, 0, :] / (self.h[:, None] / m) ** m  # (ntst, n)
        mid = self.edges[:-1] + 0.5 * self.h
        gap = np.diff(np.concatenate([mid, [mid[0] + 1.0]]))
        d_next = np.abs(np.roll(dm, -1, axis=0) - dm) / gap[:, None]
        d_prev = np.roll(d_next, 1, axis=0)
        density = np.max(0.5 * (d_next + d_prev), axis=1) ** (1.0 / (m + 1))
        density = np.maximum(density, 0.05 * np.mean(density) + 1e-300)
        cumulative = np.concatenate([[0.0], np.cumsum(density * self.h)])
        targets = np.linspace(0.0, cumulative[-1], self.ntst + 1)
        edges = np.interp(targets, cumulative, self.edges)
        edges[0], edges[-1] = 0.0, 1.0
        return CollocationMesh(self.ntst, self.ncol, edges)


class OrbitSystem:
    """The collocation equations of one model's periodic orbits, with one or two free parameters.

    ``model`` is the model at the base parameter point; ``free`` names the parameters that are
    unknowns (one for a branch, two for a fold curve). Unknown vector z = (u nodes flattened, T,
    free parameters...).
    """

    def __init__(self, model: Model, free: tuple[str, ...], mesh: CollocationMesh):
        """Bind the model, free parameter names and mesh."""
        self.base = model
        self.free = tuple(free)
        self.n = model.state_size
        self._models: dict[tuple[float, ...], Model] = {}
        self.set_mesh(mesh)

    def set_mesh(self, mesh: CollocationMesh) -> None:
        """Use another mesh (same or other sizes); vectors of the old mesh need :meth:`remesh`."""
        self.mesh = mesh
        self.nu = mesh.n_nodes * self.n
        self._pattern = self._sparsity()

    def remesh(self, vector: np.ndarray, old: CollocationMesh) -> np.ndarray:
        """Carry an unknown (or tangent) vector from mesh ``old`` to the current mesh by interpolation."""
        nu_old = old.n_nodes * self.n
        u_old = vector[:nu_old].reshape(old.n_nodes, self.n)
        u_new = old.evaluate(u_old, self.mesh.tau)
        return np.concatenate([u_new.ravel(), vector[nu_old:]])

    # ---------------------------------------------------------------- unpacking and models
    def split(self, z: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """Return (u nodes (n_nodes, n), period T, free parameter values)."""
        return z[: self.nu].reshape(self.mesh.n_nodes, self.n), float(z[self.nu]), z[self.nu + 1 :]

    def join(self, u: np.ndarray, period: float, params) -> np.ndarray:
        """Inverse of :meth:`split`."""
        return np.concatenate([np.ravel(u), [period], np.atleast_1d(np.asarray(params, dtype=float))])

    def model_at(self, params) -> Model:
        """Return the model with the free parameters set (cached: rebuilding validates every parameter)."""
        key = tuple(float(v) for v in np.atleast_1d(params))
        model = self._models.get(key)
        if model is None:
            if len(self._models) > 64:
                self._models.clear()
            model = self.base.with_params(**dict(zip(self.free, key, strict=True)))
            self._models[key] = model
        return model

    def _scale(self, x: np.ndarray) -> np.ndarray:
        return _FD_STATE * np.maximum(1.0, np.abs(x))

    # ---------------------------------------------------------------- right-hand side pieces
    def colloc_states(self, u: np.ndarray) -> np.ndarray:
        """States at the Gauss points, shape (ntst, ncol, n)."""
        lb, _ = self.mesh.colloc_basis
        return np.einsum("ik,jkn->jin", lb, self.mesh.intervals(u))

    def colloc_derivs(self, u: np.ndarray) -> np.ndarray:
        """du/dtau at the Gauss points, shape (ntst, ncol, n)."""
        _, ds = self.mesh.colloc_basis
        return np.einsum("ik,jkn->jin", ds, self.mesh.intervals(u)) / self.mesh.h[:, None, None]

    def state_jacobians(self, model: Model, x: np.ndarray) -> np.ndarray:
        """df/dx at states ``x`` (..., n): shape (..., n, n), by one ensemble of central differences."""
        n = self.n
        h = self._scale(x)  # (..., n)
        eye = np.eye(n)
        plus = x[..., None, :] + eye * h[..., None, :]
        minus = x[..., None, :] - eye * h[..., None, :]
        both = model.rhs(np.stack([plus, minus]))  # (2, ..., n(pert), n(out))
        jac = (both[0] - both[1]) / (2.0 * h[..., :, None])  # [..., pert j, out i]
        return np.swapaxes(jac, -1, -2)

    def param_derivative(self, params: np.ndarray, x: np.ndarray, which: int) -> np.ndarray:
        """df/dp_which at states ``x`` by central differences of the rebuilt model."""
        step = 1e-6 * max(1.0, abs(float(params[which])))
        up, down = np.array(params, dtype=float), np.array(params, dtype=float)
        up[which] += step
        down[which] -= step
        return (self.model_at(up).rhs(x) - self.model_at(down).rhs(x)) / (2.0 * step)

    # ---------------------------------------------------------------- equations
    def phase_weights(self, u_ref: np.ndarray) -> np.ndarray:
        """Node coefficients c with int <u, u_ref'> dtau = sum(c * u) (u_ref' from the polynomial)."""
        lb, _ = self.mesh.colloc_basis
        d_ref = self.colloc_derivs(u_ref)  # (ntst, ncol, n)
        w = self.mesh.gauss[1]
        per = self.mesh.h[:, None, None] * np.einsum("i,ik,jin->jkn", w, lb, d_ref)  # (ntst, m+1, n)
        out = np.zeros((self.mesh.n_nodes, self.n))
        m = self.mesh.ncol
        for k in range(m + 1):
            out[k : k + m * self.mesh.ntst : m] += per[:, k]
        return out

    def residual(self, z: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """Collocation, periodicity and phase residuals (length nu + 1)."""
        u, period, params = self.split(z)
        model = self.model_at(params)
        x = self.colloc_states(u)
        colloc = self.colloc_derivs(u) - period * model.rhs(x)
        return np.concatenate([colloc.ravel(), u[0] - u[-1], [np.sum(phase * u)]])

    def _sparsity(self):
        m, n, ntst = self.mesh.ncol, self.n, self.mesh.ntst
        j, i, a, k, b = np.meshgrid(
            np.arange(ntst), np.arange(m), np.arange(n), np.arange(m + 1), np.arange(n), indexing="ij"
        )
        rows = ((j * m + i) * n + a).ravel()
        cols = ((j * m + k) * n + b).ravel()
        return rows, cols

    def blocks(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (collocation blocks (ntst, ncol, n, ncol+1, n), f at Gauss points, df/dx there)."""
        u, period, params = self.split(z)
        model = self.model_at(params)
        x = self.colloc_states(u)
        jac = self.state_jacobians(model, x)  # (ntst, m, n, n)
        lb, ds = self.mesh.colloc_basis
        eye = np.eye(self.n)
        inv_h = 1.0 / self.mesh.h[:, None, None, None, None]
        block = (ds[None, :, None, :, None] * inv_h) * eye[None, None, :, None, :] - period * (
            lb[None, :, None, :, None] * jac[:, :, :, None, :]
        )
        return block, model.rhs(x), jac

    def jacobian(self, z: np.ndarray, phase: np.ndarray) -> sp.csr_matrix:
        """Sparse Jacobian of :meth:`residual` with respect to z: shape (nu + 1, len(z))."""
        u, period, params = self.split(z)
        block, f, _ = self.blocks(z)
        rows, cols = self._pattern
        n, nu = self.n, self.nu
        ncoll = self.mesh.ntst * self.mesh.ncol * n
        x = self.colloc_states(u)
        extra_cols = [-f.ravel()]  # d/dT
        for which in range(len(self.free)):
            extra_cols.append(-period * self.param_derivative(params, x, which).ravel())
        r_extra = np.repeat(np.arange(ncoll), len(extra_cols))
        c_extra = np.tile(nu + np.arange(len(extra_cols)), ncoll)
        v_extra = np.stack(extra_cols, axis=1).ravel()
        per_rows = ncoll + np.arange(n)
        r_per = np.concatenate([per_rows, per_rows])
        c_per = np.concatenate([np.arange(n), nu - n + np.arange(n)])
        v_per = np.concatenate([np.ones(n), -np.ones(n)])
        r_ph = np.full(nu, ncoll + n)
        c_ph = np.arange(nu)
        all_rows = np.concatenate([rows, r_extra, r_per, r_ph])
        all_cols = np.concatenate([cols, c_extra, c_per, c_ph])
        values = np.concatenate([block.ravel(), v_extra, v_per, phase.ravel()])
        return sp.csr_matrix((values, (all_rows, all_cols)), shape=(nu + 1, z.size))

    # ---------------------------------------------------------------- Floquet multipliers
    def monodromy(self, z: np.ndarray) -> np.ndarray:
        """Monodromy matrix from the collocation blocks by condensation (product of transfer matrices)."""
        block, _, _ = self.blocks(z)
        m, n = self.mesh.ncol, self.n
        ntst = self.mesh.ntst
        b = block.reshape(ntst, m * n, (m + 1) * n)
        first, rest = b[:, :, :n], b[:, :, n:]
        transfer = -np.linalg.solve(rest, first)[:, -n:, :]  # u_end = P_j u_start
        mono = np.eye(n)
        for j in range(ntst):
            mono = transfer[j] @ mono
        return mono

    def multipliers(self, z: np.ndarray) -> np.ndarray:
        """Floquet multipliers, largest modulus first."""
        mu = np.linalg.eigvals(self.monodromy(z))
        return mu[np.argsort(-np.abs(mu))]

    # ---------------------------------------------------------------- fold test function pieces
    def a_times(self, z: np.ndarray, v: np.ndarray, phase: np.ndarray, params=None) -> np.ndarray:
        """(d residual / d(u, T)) v without assembling, optionally at other free parameter values."""
        u, period, own = self.split(z)
        model = self.model_at(own if params is None else params)
        x = self.colloc_states(u)
        vu = v[: self.nu].reshape(self.mesh.n_nodes, self.n)
        vt = v[self.nu]
        vx = self.colloc_states(vu)
        jv = self._jvp(model, x, vx)
        colloc = self.colloc_derivs(vu) - period * jv - vt * model.rhs(x)
        return np.concatenate([colloc.ravel(), vu[0] - vu[-1], [np.sum(phase * vu)]])

    def _jvp(self, model: Model, x: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """df/dx(x) direction, by a central difference along the direction (per point)."""
        norm = np.linalg.norm(direction, axis=-1, keepdims=True)
        scale = 1e-6 * np.maximum(1.0, np.linalg.norm(x, axis=-1, keepdims=True))
        eps = np.where(norm > 0, scale / np.where(norm > 0, norm, 1.0), 0.0)
        both = model.rhs(np.stack([x + eps * direction, x - eps * direction]))
        safe = np.where(eps > 0, eps, 1.0)
        return np.where(eps > 0, (both[0] - both[1]) / (2.0 * safe), 0.0)

    def fold_gradient(self, z: np.ndarray, v: np.ndarray, w: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """Return d/dz of w^T A(z) v, A = d residual / d(u, T) (so dg/dz = -this for the bordered g).

        The u part comes from the Gauss points only: h(x) = w_ji . (T J(x) V_ji + v_T f(x)) enters A v
        with a minus sign, and its x-gradient (second derivatives of f) is taken by central
        differences over one ensemble of states.
        """
        u, period, params = self.split(z)
        model = self.model_at(params)
        n, m, ntst = self.n, self.mesh.ncol, self.mesh.ntst
        x = self.colloc_states(u)  # (ntst, m, n)
        vu = v[: self.nu].reshape(self.mesh.n_nodes, n)
        vt = v[self.nu]
        vx = self.colloc_states(vu)
        wc = w[: ntst * m * n].reshape(ntst, m, n)
        step = 1e-4 * np.maximum(1.0, np.abs(x))  # (ntst, m, n)
        eye = np.eye(n)
        shifted = np.stack(
            [x[..., None, :] + eye * step[..., None, :], x[..., None, :] - eye * step[..., None, :]]
        )

        def h_of(states):
            jv = self._jvp(model, states, np.broadcast_to(vx[..., None, :], states.shape))
            rhs = model.rhs(states)
            return np.sum(wc[..., None, :] * (period * jv + vt * rhs), axis=-1)

        hv = h_of(shifted)  # (2, ntst, m, n(pert))
        grad_x = -(hv[0] - hv[1]) / (2.0 * step)  # d(w.Av)/dx at Gauss points: (ntst, m, n)
        lb, _ = self.mesh.colloc_basis
        per = np.einsum("ik,jin->jkn", lb, grad_x)  # (ntst, m+1, n)
        grad_u = np.zeros((self.mesh.n_nodes, n))
        for k in range(m + 1):
            grad_u[k : k + m * ntst : m] += per[:, k]
        # d/dT: A v holds -T J V in the collocation rows.
        grad_t = -np.sum(wc * self._jvp(model, x, vx))
        grad_p = []
        for which in range(len(self.free)):
            h = 1e-6 * max(1.0, abs(float(params[which])))
            up, down = np.array(params, dtype=float), np.array(params, dtype=float)
            up[which] += h
            down[which] -= h
            grad_p.append(
                (np.dot(w, self.a_times(z, v, phase, up)) - np.dot(w, self.a_times(z, v, phase, down)))
                / (2 * h)
            )
        return np.concatenate([grad_u.ravel(), [grad_t], grad_p])

    def a_matrix(self, z: np.ndarray, phase: np.ndarray) -> sp.csc_matrix:
        """D residual / d(u, T): the square matrix that is singular at a fold of cycles."""
        return self.jacobian(z, phase)[:, : self.nu + 1].tocsc()

    # ---------------------------------------------------------------- measures
    def amplitudes(self, z: np.ndarray, names: list[str], per_interval: int = 12) -> dict[str, float]:
        """Half peak-to-peak of each named (public) state over the orbit."""
        u, _, _ = self.split(z)
        dense = self.mesh.dense(u, per_interval)
        return {name: float(0.5 * (dense[:, i].max() - dense[:, i].min())) for i, name in enumerate(names)}

    def profile(self, z: np.ndarray, per_interval: int = 4) -> np.ndarray:
        """Return the orbit's states sampled over one period (tau uniform), shape (samples, n)."""
        u, _, _ = self.split(z)
        return self.mesh.dense(u, per_interval)


def fourier_start(eigenvector: np.ndarray, mesh: CollocationMesh) -> np.ndarray:
    """Node values of Re(eigenvector exp(2 pi i tau)): the shape of the small cycle born at a Hopf point."""
    phase = np.exp(2j * math.pi * mesh.tau)
    return np.real(phase[:, None] * eigenvector[None, :])
