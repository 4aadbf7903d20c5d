"""An inviscid fluid layer under a periodic membrane by linear potential flow, as an outside
fluid node: no particles, one FFT per step. Per Fourier mode k of the membrane's motion
the fluid below it, a layer of depth H over a flat floor, presses on it with

    p_k = -rho a_k / (k tanh kH) - rho g eta_k        (k != 0)

(Lamb, Hydrodynamics, sections 227-230: the added mass rho / (k tanh kH) per unit area, and
the hydrostatic restoring pressure), a_k the mode's acceleration over the step; the mean
pressure is the membrane's volume multiplier's. H is the mean of eta, the layer's volume
over its length. Reads `fluid.rho`, `fluid.gravity` and the membrane's mesh.

    cosim run membrane-wave --set 'fluid.command=["python3", "examples/python/fluid_potential.py"]'
"""

import numpy as np

from cosim_node import FLUID_SCALARS, Formula, Solver, run


class PotentialLayer(Solver):
    name = "potential-flow"

    def __init__(self, scene):
        m, f = scene["membrane"], scene["fluid"]
        if m["boundary"] != "periodic":
            raise ValueError("potential-flow: the layer is periodic; set membrane.boundary = \"periodic\"")
        self.length, self.n = m["length"], m["elements"]
        self.rho, self.g = f["rho"], -f["gravity"][1]
        x = np.arange(self.n) * self.length / self.n
        eta0 = Formula(m["eta0"])(x=x, L=self.length, t=0.0) * np.ones(self.n)
        eta_t0 = Formula(m["eta_t0"])(x=x, L=self.length, t=0.0) * np.ones(self.n)
        self.depth = eta0.mean()
        if not self.depth > 0.0:
            raise ValueError(f"potential-flow: the layer's depth (the mean of membrane.eta0) is {self.depth}")
        k = 2.0 * np.pi * np.fft.rfftfreq(self.n, d=self.length / self.n)
        with np.errstate(divide="ignore"):
            self.added = np.where(k > 0.0, self.rho / (k * np.tanh(k * self.depth)), 0.0)
        self.eta, self.eta_t = eta0, eta_t0 - eta_t0.mean()
        self.time = 0.0

    def hello(self):
        # [particles, fluid particles, spacing, particle mass]: a fluid without particles.
        return [0.0, 0.0, self.length / self.n, 0.0]

    def initial_state(self):
        return self.state(np.zeros(self.n))

    def advance(self, step, t, dt, inputs):
        eta, eta_t = inputs[: self.n], inputs[self.n :]
        acceleration = (eta_t - self.eta_t) / dt
        self.eta, self.eta_t, self.time = eta.copy(), eta_t.copy(), t + dt
        return self.state(acceleration)

    def state(self, acceleration):
        a = np.fft.rfft(acceleration)
        f_p = -np.fft.irfft(self.added * a, self.n) - self.rho * self.g * (self.eta - self.eta.mean())
        scalars = dict.fromkeys(FLUID_SCALARS, 0.0)
        scalars.update(time=self.time, substeps=1.0, kinetic_energy=self.kinetic_energy(), fluid_area=self.depth * self.length)
        return np.concatenate([f_p, np.zeros(self.n), [scalars[s] for s in FLUID_SCALARS]])

    def kinetic_energy(self):
        """rho/2 times the integral of phi phi_y over the membrane: per mode |v_k|^2 / (k tanh kH)."""
        v = np.fft.rfft(self.eta_t) / self.n
        weight = np.full(v.size, 2.0)
        weight[0] = 0.0
        if self.n % 2 == 0:
            weight[-1] = 1.0
        return 0.5 * self.length * float(np.sum(weight * self.added * np.abs(v) ** 2))


run(PotentialLayer)
