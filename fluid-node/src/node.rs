//! The fluid node process: builds the MPS solver from the scene and answers the
//! orchestrator's commands (schemas::node_loop) until told to finish; failures go back as
//! `Reply::Error`.

use crate::boundary::InterfaceSpec;
use crate::particles::Particles;
use crate::solver::{build_coupled, FluidError, FluidSolver, FluidState};
use crate::StepDiagnostics;
use schemas::node_loop::{send_state, serve, Identity, NodeSetup, Stepper};
use schemas::services::{orphan_check, NodeArgs, NodeEnd};
use schemas::wire::{layout, Command, Reply, ReplyKind, FLAG_SNAPSHOT, PROTOCOL_VERSION};

/// Run the node to completion; returns the process exit code.
///
/// The node runs on a worker of its thread pool (RAYON_NUM_THREADS, or one per core), not
/// beside it: from outside, every parallel loop hands its work over and the pool's threads,
/// idling between loops, would compete for the cores with the pressure solve's two lanes,
/// which meet at a spin barrier (measured in docs/design-notes.md).
pub fn run(args: &NodeArgs) -> i32 {
    let outcome = match rayon::ThreadPoolBuilder::new().build() {
        Ok(pool) => pool.install(|| schemas::services::outlive_terminal_signals().and_then(|()| start(args))),
        Err(e) => Err(format!("thread pool: {e}")),
    };
    match outcome {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("fluid node: {e}");
            2
        }
    }
}

/// What a fluid checkpoint holds: the state a step is repeated from, and where the neighbour
/// lists the next step reuses were built (see [`FluidSolver::neighbour_anchor`]).
#[derive(serde::Serialize, serde::Deserialize)]
pub struct FluidCheckpoint {
    state: FluidState,
    last: StepDiagnostics,
    anchor: Vec<[f64; 2]>,
}

/// The solver with what the wire needs besides it: what the node process serves, and what
/// an orchestrator steps in its own process through the same [`Stepper`].
pub struct FluidNode {
    solver: Box<dyn FluidSolver>,
    last: StepDiagnostics,
    /// Membrane nodes this fluid is coupled to (0: none).
    n: usize,
    /// Valves.
    v: usize,
}

/// The membrane's start at its nodes as the scene gives it: (eta0, eta_t0).
pub fn membrane_start(scene: &schemas::scene::Scene) -> Result<(Vec<f64>, Vec<f64>), String> {
    use schemas::formula::Formula;
    use schemas::scene::{sample_membrane, MEMBRANE_FORMULA_VARS};
    let m = &scene.membrane;
    let x = scene.membrane_x();
    let at_nodes = |key: &str, src: &str| -> Result<Vec<f64>, String> {
        let f = Formula::compile(src, MEMBRANE_FORMULA_VARS).map_err(|e| format!("membrane.{key}: {e}"))?;
        sample_membrane(&f, &x, 0.0, m.length, key)
    };
    Ok((at_nodes("eta0", &m.eta0)?, at_nodes("eta_t0", &m.eta_t0)?))
}

/// The membrane's mesh and start as the scene gives them, if a membrane bounds the fluid.
pub fn interface_of(scene: &schemas::scene::Scene) -> Result<Option<InterfaceSpec>, String> {
    use schemas::scene::BoundaryKind;
    if !scene.coupled() {
        return Ok(None);
    }
    let m = &scene.membrane;
    let (eta0, eta_t0) = membrane_start(scene)?;
    Ok(Some(InterfaceSpec {
        length: m.length,
        elements: m.elements,
        periodic: m.boundary == BoundaryKind::Periodic,
        eta0,
        eta_t0,
    }))
}

impl FluidNode {
    /// The solver a scene describes, checked as the node checks it (`file` names the scene in
    /// messages).
    pub fn from_scene(scene: &schemas::scene::Scene, file: &str) -> Result<Self, String> {
        crate::check_scene(scene, file).map_err(|e| e.to_string())?;
        let solver = build_coupled(&scene.fluid, scene.time.dt, interface_of(scene)?).map_err(|e| e.to_string())?;
        let n = solver.interface_nodes();
        let v = solver.valve_angles().len();
        Ok(FluidNode {
            solver,
            last: StepDiagnostics::default(),
            n,
            v,
        })
    }

    /// The solver's name and the payload of its hello.
    pub fn hello(&self) -> (&'static str, layout::FluidHello) {
        let s = &self.solver;
        let info = layout::FluidHello {
            particles: s.particles().len() as f64,
            fluid_particles: s.particles().fluid_indices().len() as f64,
            spacing: s.spacing(),
            particle_mass: s.particle_mass(),
        };
        (s.name(), info)
    }
}

impl FluidNode {
    /// Err naming the step and the first value of the state that is not finite: a particle's
    /// position, velocity or pressure, a load, a valve's angle or a diagnostic. The solver
    /// checks positions and velocities in each sub-step; this checks all it reports.
    fn check_finite(&self) -> Result<(), FluidError> {
        let (s, step) = (&*self.solver, self.solver.steps());
        let p = s.particles();
        let finite = |v: [f64; 2]| v[0].is_finite() && v[1].is_finite();
        let particle = (0..p.len()).find_map(|i| match () {
            _ if !finite(p.position[i]) => Some((i, "position")),
            _ if !finite(p.velocity[i]) => Some((i, "velocity")),
            _ if !p.pressure[i].is_finite() => Some((i, "pressure")),
            _ => None,
        });
        if let Some((index, quantity)) = particle {
            let (id, kind) = (p.id[index], p.kind[index]);
            return Err(FluidError::NonFinite { step, index, id, kind, quantity });
        }
        let (f_p, f_v) = s.loads();
        for (quantity, loads) in [("f_p", f_p), ("f_v", f_v)] {
            if let Some(node) = loads.iter().position(|v| !v.is_finite()) {
                return Err(FluidError::NonFiniteLoad { step, quantity, node, value: loads[node] });
            }
        }
        let d = &self.last;
        let mut scalars = vec![
            ("kinetic energy", d.kinetic_energy),
            ("potential energy", d.potential_energy),
            ("fluid area", d.fluid_area),
            ("flux", d.flux),
            ("mean x-velocity", d.mean_vx),
            ("largest speed", d.max_speed),
            ("Courant number", d.courant),
            ("pressure-solve residual", d.ppe_residual),
        ];
        scalars.extend(s.valve_angles().into_iter().map(|a| ("valve angle", a)));
        match scalars.into_iter().find(|(_, v)| !v.is_finite()) {
            Some((quantity, value)) => Err(FluidError::NonFiniteScalar { step, quantity, value }),
            None => Ok(()),
        }
    }
}

fn start(args: &NodeArgs) -> Result<(), String> {
    let NodeSetup {
        scene,
        timeout,
        spin,
        node,
        scene_hash,
    } = NodeSetup::open(args)?;
    let mut alive = orphan_check();
    let mut fluid = match FluidNode::from_scene(&scene, &args.scene.display().to_string()) {
        Ok(f) => f,
        Err(e) => {
            // Open the channels anyway, so that the orchestrator hears why.
            let end = NodeEnd::node(&node, &args.run, &args.role, 1, spin).map_err(|e| e.to_string())?;
            end.wait_for_peer(timeout, &mut alive)
                .map_err(|e| format!("waiting for the orchestrator: {e}"))?;
            return Err(end.report_error(0, 0.0, e));
        }
    };
    let k = fluid.solver.particles().len();
    let end = NodeEnd::node(
        &node,
        &args.run,
        &args.role,
        layout::fluid_out_len(fluid.n, fluid.v, Some(k)),
        spin,
    )
    .map_err(|e| e.to_string())?;
    end.wait_for_peer(timeout, &mut alive)
        .map_err(|e| format!("waiting for the orchestrator: {e}"))?;

    let (name, info) = fluid.hello();
    let mut hello = Reply::new(ReplyKind::Hello, 0, 0.0, name);
    hello.value = PROTOCOL_VERSION;
    end.send(hello, layout::FluidHello::LEN, |p| info.write_to(p))
        .map_err(|e| e.to_string())?;
    send_state(&end, &fluid, FLAG_SNAPSHOT, 0.0)?;
    let id = Identity {
        role: &args.role,
        scene_hash: &scene_hash,
    };
    serve(&end, &mut fluid, &id, alive)
}

impl Stepper for FluidNode {
    type Saved = (FluidState, StepDiagnostics);

    fn step_index(&self) -> u64 {
        self.solver.steps()
    }

    fn time(&self) -> f64 {
        self.solver.time()
    }

    fn save(&self) -> Self::Saved {
        (self.solver.save(), self.last)
    }

    fn saved_step(saved: &Self::Saved) -> u64 {
        saved.0.steps
    }

    fn restore(&mut self, saved: &Self::Saved) {
        self.solver.restore(&saved.0);
        self.last = saved.1;
    }

    type Durable = FluidCheckpoint;

    fn durable(&self) -> FluidCheckpoint {
        FluidCheckpoint {
            state: self.solver.save(),
            last: self.last,
            anchor: self.solver.neighbour_anchor().to_vec(),
        }
    }

    fn resume(&mut self, d: FluidCheckpoint) -> Result<(), String> {
        let (saved, own) = (&d.state, self.solver.save());
        let (b, ob) = (&saved.boundary, &own.boundary);
        if saved.particles.len() != own.particles.len() || b.eta.len() != ob.eta.len() || b.valves.len() != ob.valves.len() {
            return Err(format!(
                "the saved fluid has {} particles, {} membrane nodes and {} valves; this one {}, {} and {}",
                saved.particles.len(),
                b.eta.len(),
                b.valves.len(),
                own.particles.len(),
                ob.eta.len(),
                ob.valves.len()
            ));
        }
        self.solver.restore(&d.state);
        self.last = d.last;
        self.solver.rebuild_neighbours(&d.anchor).map_err(|e| e.to_string())
    }

    fn advance(&mut self, cmd: &Command, input: &[f64]) -> Result<(), String> {
        if self.n > 0 {
            if input.len() != layout::fluid_in_len(self.n) {
                return Err(format!(
                    "the membrane boundary has {} values, {} expected (eta and eta_t at {} nodes)",
                    input.len(),
                    layout::fluid_in_len(self.n),
                    self.n
                ));
            }
            let (eta, eta_t) = input.split_at(self.n);
            self.solver.set_interface(eta, eta_t).map_err(|e| e.to_string())?;
        }
        self.last = self.solver.step(cmd.dt).map_err(|e| e.to_string())?;
        self.check_finite().map_err(|e| e.to_string())
    }

    fn state_len(&self, flags: u32) -> usize {
        let snapshot = flags & FLAG_SNAPSHOT != 0;
        layout::fluid_out_len(self.n, self.v, snapshot.then_some(self.solver.particles().len()))
    }

    fn write_state(&self, flags: u32, seconds: f64, out: &mut [f64]) {
        let (fluid, d, n) = (&*self.solver, &self.last, self.n);
        let p = fluid.particles();
        let (f_p, f_v) = fluid.loads();
        out[..n].copy_from_slice(f_p);
        out[n..2 * n].copy_from_slice(f_v);
        let s = &mut out[2 * n..];
        let st = d.stages;
        let fluid_count = p.kind.iter().filter(|k| k.is_fluid()).count();
        let fluid_count = fluid_count as f64;
        let scalars = layout::FluidScalars {
            time: fluid.time(),
            substeps: d.substeps as f64,
            ppe_iterations: d.ppe_iterations as f64,
            ppe_max_iterations: d.ppe_max_iterations as f64,
            ppe_residual: d.ppe_residual,
            unknowns: d.unknowns as f64,
            free_surface: d.free_surface as f64,
            collisions: d.collisions as f64,
            min_distance: d.min_distance,
            max_speed: d.max_speed,
            courant: d.courant,
            seconds_neighbours: st.neighbours,
            seconds_explicit: st.explicit,
            seconds_collision: st.collision,
            seconds_assemble: st.assemble,
            seconds_solve: st.solve,
            seconds_correct: st.correct,
            seconds_step: seconds,
            fluid_particles: fluid_count,
            fluid_mass: fluid_count * fluid.particle_mass(),
            kinetic_energy: d.kinetic_energy,
            fluid_area: d.fluid_area,
            flux: d.flux,
            mean_vx: d.mean_vx,
            potential_energy: d.potential_energy,
        };
        scalars.write_to(s);
        let s = &mut s[layout::FluidScalars::LEN..];
        s[..self.v].copy_from_slice(&fluid.valve_angles());
        if flags & FLAG_SNAPSHOT != 0 {
            write_snapshot(p, &mut s[self.v..]);
        }
    }
}

fn write_snapshot(p: &Particles, out: &mut [f64]) {
    let k = p.len();
    let (x, rest) = out.split_at_mut(k);
    let (y, rest) = rest.split_at_mut(k);
    let (vx, rest) = rest.split_at_mut(k);
    let (vy, rest) = rest.split_at_mut(k);
    let (pr, rest) = rest.split_at_mut(k);
    let (kind, id) = rest.split_at_mut(k);
    for i in 0..k {
        x[i] = p.position[i][0];
        y[i] = p.position[i][1];
        vx[i] = p.velocity[i][0];
        vy[i] = p.velocity[i][1];
        pr[i] = p.pressure[i];
        kind[i] = p.kind[i].code();
        id[i] = p.id[i] as f64;
    }
}
