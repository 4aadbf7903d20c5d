"""The membrane node's `dmf-exact` solver (membrane-node/src/dmf_exact.rs) as an outside
node in numpy: each step minimises the discrete Morse flow functional J_n over the
constant-volume set by its KKT system, a tridiagonal solve (cyclic for periodic ends) plus
a rank-one volume correction. Its logged states equal the built-in solver's to round-off.

    cosim run string --set 'membrane.command=["python3", "examples/python/membrane_dmf.py"]'
"""

import numpy as np

from cosim_node import Formula, Solver, run


def total(a):
    """The sum from the left, as the built-in solver adds."""
    return np.cumsum(a)[-1] if len(a) else 0.0


class Tridiagonal:
    """The symmetric Toeplitz matrix tridiag(off, diag, off), corners `off` when cyclic,
    factorised once (Thomas; cyclic by Sherman-Morrison, as membrane-node's tridiag.rs)."""

    def __init__(self, n, diag, off, cyclic):
        self.off, self.cyclic = off, cyclic
        d = [diag] * n
        if cyclic:
            g = -diag
            d[0] -= g
            d[-1] -= off * off / g
        self.inv, self.scaled = [], []
        for i in range(n):
            pivot = d[0] if i == 0 else d[i] - off * self.scaled[i - 1]
            self.inv.append(1.0 / pivot)
            self.scaled.append(off * self.inv[i])
        if cyclic:
            q = [0.0] * n
            q[0], q[-1] = g, off
            self.q = np.array(self._thomas(q))
            self.v_last = off / g
            self.denominator = 1.0 + self.q[0] + self.v_last * self.q[-1]

    def _thomas(self, r):
        n, off, inv, scaled = len(r), self.off, self.inv, self.scaled
        r[0] *= inv[0]
        for i in range(1, n):
            r[i] = (r[i] - off * r[i - 1]) * inv[i]
        for i in range(n - 2, -1, -1):
            r[i] -= scaled[i] * r[i + 1]
        return r

    def solve(self, rhs):
        y = np.array(self._thomas(rhs.tolist()))
        if self.cyclic:
            y = y - (y[0] + self.v_last * y[-1]) / self.denominator * self.q
        return y


class DmfExact(Solver):
    name = "dmf-exact (python)"

    def __init__(self, scene):
        m, self.dt = scene["membrane"], scene["time"]["dt"]
        self.sigma, self.gamma, self.length = m["sigma"], m["gamma"], m["length"]
        self.periodic = m["boundary"] == "periodic"
        elements = m["elements"]
        self.hx = hx = self.length / elements
        n = elements if self.periodic else elements + 1
        self.x = np.arange(n) * hx
        self.free = slice(0, n) if self.periodic else slice(1, n - 1)
        self.weight = np.full(n, hx)
        if not self.periodic:
            self.weight[[0, -1]] = 0.5 * hx
        self.force = Formula(m["force"])
        self.steady = None if self.force.uses("t") else self.load_density(0.0)

        eta0 = self.sample(m["eta0"])
        self.ends = eta0.copy()
        self.ends[self.free] = 0.0
        self.volume0 = self.volume(eta0)
        self.free_volume = hx * total(eta0[self.free])
        self.eta, self.prev = eta0, self.start(eta0, self.sample(m["eta_t0"]), self.load_density(0.0))
        self.last = (0.0, 0.0, 0.0)  # lambda, iterations, residual
        self.work = (0.0, 0.0)  # of the force and of the fluid's loads over the last step

        self.mass = self.sigma * hx / (self.dt * self.dt)
        k = self.gamma / hx
        count = len(self.x[self.free])
        self.factor = Tridiagonal(count, self.mass + 2.0 * k, -k, self.periodic)
        self.z = self.factor.solve(np.full(count, hx))
        self.wz = hx * total(self.z)
        self.pull = self.gamma * self.stiffness(self.ends)

    def sample(self, source):
        return Formula(source)(x=self.x, t=0.0, L=self.length)

    def load_density(self, t):
        return self.force(x=self.x, t=t, L=self.length)

    def volume(self, eta):
        return total(self.weight * eta)

    def stiffness(self, v):
        """Rows of the assembled stiffness K at the free nodes, applied to a nodal v."""
        if self.periodic:
            return (2.0 * v - np.roll(v, 1) - np.roll(v, -1)) / self.hx
        return (2.0 * v[1:-1] - v[:-2] - v[2:]) / self.hx

    def start(self, eta0, eta_t0, load0):
        """The virtual level eta^{-1}: a Taylor step back with the volume-neutral velocity
        and the constrained acceleration (membrane-node/src/start.rs)."""
        f, dt = self.free, self.dt
        force = -self.gamma * self.stiffness(eta0) / self.hx + load0[f]
        count = float(len(force))
        lambda0 = -total(force) / count
        v0 = eta_t0[f] - total(eta_t0[f]) / count
        prev = eta0.copy()
        prev[f] = eta0[f] - dt * v0 + 0.5 * dt * dt * ((force + lambda0) / self.sigma)
        return prev

    def energy(self):
        d = (self.eta - self.prev)[self.free]
        kinetic = self.sigma / (2.0 * self.dt * self.dt) * (self.hx * total(d * d))
        e = np.diff(self.eta)
        sq = total(e * e) + ((self.eta[0] - self.eta[-1]) ** 2 if self.periodic else 0.0)
        return kinetic + 0.5 * self.gamma * (sq / self.hx)

    def state(self):
        lam, iterations, residual = self.last
        eta_t = (self.eta - self.prev) / self.dt
        scalars = [self.volume(self.eta), lam, iterations, residual, self.energy(), 0.0, *self.work]
        return np.concatenate([self.eta, eta_t, scalars])

    def hello(self):
        return self.x

    def initial_state(self):
        return self.state()

    def advance(self, step, t, dt, inputs):
        n, f = len(self.x), self.free
        fluid = inputs[:n] + inputs[n:]
        load = (self.steady if self.steady is not None else self.load_density(t)) + fluid
        b = self.mass * (2.0 * self.eta[f] - self.prev[f]) + self.hx * load[f] - self.pull
        free = self.factor.solve(b)
        lam = (self.free_volume - self.hx * total(free)) / self.wz
        eta = self.ends.copy()
        eta[f] = free + lam * self.z
        # the loads' work over the step in the scheme's balance: hx sum f (eta^{n+1} - eta^n)
        step = (eta - self.eta)[f]
        whole, of_fluid = self.hx * total(load[f] * step), self.hx * total(fluid[f] * step)
        self.work = (whole - of_fluid, of_fluid)
        self.eta, self.prev = eta, self.eta
        self.last = (lam, 1.0, abs((self.volume(eta) - self.volume0) / self.volume0))
        return self.state()

    def save(self):
        return self.eta, self.prev, self.last

    def restore(self, saved):
        self.eta, self.prev, self.last = saved
        self.work = (0.0, 0.0)

    def save_checkpoint(self, path):
        with open(path, "wb") as f:
            np.savez(f, eta=self.eta, prev=self.prev, last=np.array(self.last))

    def load_checkpoint(self, path):
        with open(path, "rb") as f, np.load(f) as saved:
            self.eta, self.prev = saved["eta"].copy(), saved["prev"].copy()
            self.last = tuple(float(v) for v in saved["last"])
        self.work = (0.0, 0.0)
        return self.state()


if __name__ == "__main__":
    run(DmfExact)
