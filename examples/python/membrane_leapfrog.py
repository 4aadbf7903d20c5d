"""sigma eta_tt = gamma eta_xx + f + f_p + f_v + lambda by leapfrog: fixed ends, from rest."""
import numpy as np
from cosim_node import Formula, Solver, run


class Leapfrog(Solver):
    name = "leapfrog"

    def __init__(self, scene):
        m, self.dt, self.L = scene["membrane"], scene["time"]["dt"], scene["membrane"]["length"]
        self.x = np.linspace(0.0, self.L, m["elements"] + 1)
        self.eta = self.prev = Formula(m["eta0"])(x=self.x, L=self.L)
        self.f, self.sigma, self.gamma = Formula(m["force"]), m["sigma"], m["gamma"]

    def hello(self):
        return self.x

    def initial_state(self):
        return self.state(0.0)

    def advance(self, step, t, dt, loads):
        n, e, h = len(self.x), self.eta, self.x[1]
        f = self.f(x=self.x, t=t, L=self.L) + loads[:n] + loads[n:]
        a = dt**2 / self.sigma * (self.gamma * (e[:-2] - 2 * e[1:-1] + e[2:]) / h**2 + f[1:-1])
        self.eta = e.copy()
        self.eta[1:-1] += e[1:-1] - self.prev[1:-1] + a - a.mean()  # lambda: the volume stays
        self.prev = e
        return self.state(-a.mean() * self.sigma / dt**2)

    def state(self, lam):
        volume = self.x[1] * (self.eta.sum() - (self.eta[0] + self.eta[-1]) / 2)
        return np.concatenate([self.eta, (self.eta - self.prev) / self.dt, [volume, lam, 1, 0, 0, 0, 0, 0]])


run(Leapfrog)
