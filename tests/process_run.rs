//! Runs of the real `cosim` binary: the node is its own OS process, the log is a real MCAP
//! file, and what crosses the shared memory is checked against the library run in-process.

use membrane_node::model::Membrane;
use prost::Message;
use schemas::scene::Scene;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

mod common;
use common::*;

const STRING: &str = include_str!("../orchestrator/src/scenes/string.toml");

fn states(path: &Path) -> Vec<MembraneStateMsg> {
    messages(path)
        .into_iter()
        .filter(|(t, _, _)| t == "/membrane/state")
        .map(|(_, _, d)| MembraneStateMsg::decode(d.as_slice()).expect("protobuf decodes"))
        .collect()
}

#[test]
fn string_run_matches_the_in_process_solver_bit_for_bit() {
    for solver in ["dmf-exact", "dmf-newmark", "dmf-descent"] {
        let out = out_file(&format!("string-{solver}"));
        let set = format!("membrane.solver={solver}");
        let t_end = if solver == "dmf-descent" {
            "time.t_end=0.2"
        } else {
            "time.t_end=2"
        };
        run_ok(&[
            "run",
            "string",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--set",
            &set,
            "--set",
            t_end,
        ]);
        let logged = states(&out);
        let last = logged.last().expect("a state was logged");

        let scene = Scene::load("string", STRING, &[set, t_end.to_string()]).unwrap();
        let mut m = Membrane::from_scene(&scene).unwrap();
        let n = m.nodes();
        for _ in 0..scene.steps() {
            m.advance(&vec![0.0; n], &vec![0.0; n]).unwrap();
        }
        assert_eq!(last.step, scene.steps(), "{solver}");
        assert_eq!(last.x, m.x(), "{solver}: node positions");
        let same = last.eta.iter().zip(m.eta()).all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(
            same && last.eta.len() == n,
            "{solver}: the process run differs from the library run"
        );
        assert_eq!(
            logged.first().map(|s| s.step),
            Some(0),
            "{solver}: the initial state is logged"
        );
    }
}

#[test]
fn every_channel_decodes_and_carries_the_scene() {
    let out = out_file("channels");
    run_ok(&[
        "run",
        "glass-membrane",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "time.t_end=0.5",
    ]);
    let msgs = messages(&out);
    for topic in ["/membrane/state", "/membrane/scene", "/diagnostics", "/run/summary"] {
        assert!(msgs.iter().any(|(t, _, _)| t == topic), "no message on {topic}");
    }
    for (topic, _, data) in msgs.iter().filter(|(t, _, _)| t == "/membrane/scene") {
        let u = foxglove::messages::SceneUpdate::decode(data.as_slice()).expect("SceneUpdate decodes");
        let line = &u.entities[0].lines[0];
        assert_eq!(line.points.len(), 241, "{topic}: the membrane strip has every node");
    }
    let states = states(&out);
    let points: Vec<_> = msgs.iter().filter(|(t, _, _)| t == "/membrane/points").collect();
    assert_eq!(
        points.len(),
        states.len(),
        "a point cloud of the membrane with every state"
    );
    for ((_, _, data), state) in points.iter().zip(&states) {
        let c = foxglove::messages::PointCloud::decode(data.as_slice()).expect("PointCloud decodes");
        assert_eq!(c.point_stride, 16);
        assert_eq!(c.data.len(), 16 * 241, "/membrane/points: every node");
        // node 120's y is its eta (float32)
        let y = f32::from_le_bytes(c.data[16 * 120 + 4..16 * 120 + 8].try_into().unwrap());
        assert_eq!(y, state.eta[120] as f32);
    }
    // log time is simulation time, in order
    let times: Vec<u64> = msgs
        .iter()
        .filter(|(t, _, _)| t == "/membrane/state")
        .map(|m| m.1)
        .collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(*times.last().unwrap(), 500_000_000);
    // the scene as run is inside the file
    let bytes = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    let idx = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == "scene")
        .expect("scene metadata");
    let meta = mcap::read::metadata(&bytes, idx).unwrap();
    let toml = &meta.metadata["toml"];
    let again = Scene::load("logged", toml, &[]).expect("the logged scene loads");
    assert_eq!(again.time.t_end, 0.5);
}

/// The Python readers a user would reach for (mcap + mcap-protobuf-support) decode every
/// channel. `.ci/run` installs them; elsewhere: `pip install -r tests/python/requirements.txt`.
#[test]
fn python_mcap_readers_decode_every_channel() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/python/decode_mcap.py");
    let cases: [(&str, &[&str], &[&str]); 2] = [
        (
            "string",
            &[
                "/membrane/state",
                "/membrane/scene",
                "/membrane/points",
                "/diagnostics",
                "/run/summary",
            ],
            &[
                "foxglove.SceneUpdate",
                "foxglove.PointCloud",
                "cosim.MembraneState",
                "cosim.Diagnostics",
                "cosim.RunSummary",
            ],
        ),
        (
            "dam-break",
            &["/fluid/particles", "/fluid/diagnostics", "/run/summary"],
            &["foxglove.PointCloud", "cosim.FluidDiagnostics"],
        ),
    ];
    for (scene, topics, schemas) in cases {
        let out = out_file(&format!("python-{scene}"));
        run_ok(&[
            "run",
            scene,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "time.t_end=0.01",
        ]);
        let res = python()
            .arg(script)
            .arg(&out)
            .output()
            .expect("the tests' Python runs");
        let stderr = String::from_utf8_lossy(&res.stderr);
        assert!(
            res.status.success(),
            "Python decoding failed: {stderr}"
        );
        let summary = String::from_utf8_lossy(&res.stdout);
        for topic in topics {
            assert!(
                summary.contains(&format!("\"{topic}\"")),
                "python did not see {topic}: {summary}"
            );
        }
        for schema in schemas {
            assert!(summary.contains(&format!("\"schema\": \"{schema}\"")), "{scene}: no {schema}: {summary}");
        }
        assert!(summary.contains("\"metadata\": [\"scene\"]"), "{summary}");
    }
}

/// Rerun opens the log with its own MCAP importer (`rerun mcap convert`, rerun-sdk from
/// tests/python/requirements.txt) and shows the particles and the membrane as Points3D.
#[test]
fn rerun_shows_particles_and_membrane_as_points() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/python/rerun_entities.py");
    let out = out_file("rerun-glass");
    run_ok(&[
        "run",
        "glass",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "time.t_end=0.1",
    ]);
    let rrd = out.with_extension("rrd");
    let res = python()
        .arg(script)
        .arg(&out)
        .arg(&rrd)
        .output()
        .expect("the tests' Python runs");
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(
        res.status.success(),
        "Rerun could not read the log: {stderr}"
    );
    let summary = String::from_utf8_lossy(&res.stdout);
    // {"/fluid/particles": {"rows": N, "columns": [...]}, ...}
    let entity = |name: &str| -> (usize, String) {
        let at = summary
            .find(&format!("\"{name}\": {{"))
            .unwrap_or_else(|| panic!("Rerun has no entity {name}: {summary}"));
        let body = &summary[at..];
        let body = &body[..body.find('}').unwrap_or(body.len())];
        let rows = body
            .split("\"rows\": ")
            .nth(1)
            .and_then(|r| r.split(',').next())
            .and_then(|r| r.trim().parse().ok())
            .unwrap_or(0);
        (rows, body.to_string())
    };
    let msgs = messages(&out);
    let count = |topic: &str| msgs.iter().filter(|(t, _, _)| t == topic).count();
    for topic in ["/fluid/particles", "/membrane/points"] {
        let (rows, body) = entity(topic);
        assert!(
            body.contains("Points3D:positions"),
            "{topic} is not shown as points: {body}"
        );
        assert_eq!(rows, count(topic), "{topic}: a Rerun row per message");
    }
    let (rows, _) = entity("/membrane/state");
    assert_eq!(rows, count("/membrane/state"), "every state reaches Rerun");
    let _ = std::fs::remove_file(&rrd);
}

#[test]
fn two_runs_at_once_do_not_collide() {
    let a = out_file("concurrent-a");
    let b = out_file("concurrent-b");
    let spawn = |out: &Path| {
        cosim()
            .args([
                "run",
                "string",
                "--quiet",
                "--set",
                "time.t_end=3",
                "--out",
                out.to_str().unwrap(),
            ])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (pa, pb) = (spawn(&a), spawn(&b));
    for p in [pa, pb] {
        let o = p.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (sa, sb) = (states(&a), states(&b));
    assert_eq!(sa.last().unwrap().eta, sb.last().unwrap().eta);
}

/// `string` for longer than any test waits, logged to `out`: a run to be killed.
fn endless_string(out: &Path) -> [&str; 7] {
    let out = out.to_str().unwrap();
    ["run", "string", "--quiet", "--set", "time.t_end=100000", "--out", out]
}

#[test]
fn a_killed_membrane_node_is_named_and_the_log_stays_readable() {
    let out = out_file("killed");
    let (status, took, stderr, node) = kill_first_node(&endless_string(&out));
    assert!(!status.success(), "cosim must fail when its node dies");
    assert!(took < Duration::from_secs(2), "cosim took {took:?} to notice");
    assert!(
        stderr.contains("membrane node") && stderr.contains(&node.to_string()),
        "{stderr}"
    );
    assert!(stderr.contains("signal 9"), "{stderr}");
    let logged = states(&out);
    assert!(logged.len() > 10, "the log up to the kill is readable");
    let bytes = std::fs::read(&out).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "the log was closed properly"
    );
}

#[test]
fn a_solver_failure_names_the_node_and_the_step() {
    let out = out_file("diverged");
    let stderr = run_fails(&[
        "run",
        "string",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "membrane.solver=dmf-descent",
        "--set",
        "membrane.max_iterations=5",
        "--set",
        "membrane.elements=2400",
        "--set",
        "time.dt=0.01",
    ]);
    assert!(
        stderr.contains("membrane node failed at step 2: dmf-descent") && stderr.contains("did not converge"),
        "{stderr}"
    );
    assert!(!states(&out).is_empty(), "the initial state is in the log");
}

#[test]
fn an_outside_node_command_is_what_runs() {
    let out = out_file("outside");
    let exe = env!("CARGO_BIN_EXE_cosim");
    let cmd = format!("membrane.command=[\"{exe}\", \"node\", \"membrane\"]");
    run_ok(&[
        "run",
        "string",
        "--quiet",
        "--set",
        "time.t_end=0.1",
        "--set",
        &cmd,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(states(&out).last().unwrap().step, 100);

    let missing = "membrane.command=[\"/nonexistent/solver\"]";
    let stderr = run_fails(&[
        "run",
        "string",
        "--quiet",
        "--set",
        missing,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stderr.contains("/nonexistent/solver"), "{stderr}");
}

/// `fluid.command` runs that program as the fluid: here cosim's own fluid node, started the
/// way an outside one is, which must give the built-in run's membrane bit for bit.
#[test]
fn an_outside_fluid_command_is_what_runs_and_matches_the_built_in_fluid() {
    let exe = env!("CARGO_BIN_EXE_cosim");
    let run = |name: &str, extra: &[&str]| {
        let out = out_file(name);
        let mut args = vec!["run", "glass", "--quiet", "--set", "time.t_end=0.05", "--out", out.to_str().unwrap()];
        for e in extra {
            args.extend(["--set", e]);
        }
        run_ok(&args);
        states(&out)
    };
    let cmd = format!("fluid.command=[\"{exe}\", \"node\", \"fluid\"]");
    // Implicit coupling repeats steps from the node's save.
    for (name, scheme) in [("explicit", "coupling.scheme=\"explicit\""), ("implicit", "coupling.scheme=\"implicit\"")] {
        let built_in = run(&format!("glass-{name}-built-in"), &[scheme]);
        let outside = run(&format!("glass-{name}-outside-fluid"), &[scheme, &cmd]);
        assert_eq!(built_in.len(), outside.len());
        assert!(built_in.len() > 2, "{}", built_in.len());
        for (a, b) in built_in.iter().zip(&outside) {
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!((a.step, bits(&a.eta), bits(&a.eta_t)), (b.step, bits(&b.eta), bits(&b.eta_t)), "{name}");
        }
    }

    let out = out_file("glass-missing-fluid");
    let missing = "fluid.command=[\"/nonexistent/fluid\"]";
    let stderr = run_fails(&["run", "glass", "--quiet", "--set", missing, "--out", out.to_str().unwrap()]);
    assert!(stderr.contains("/nonexistent/fluid") && stderr.contains("fluid"), "{stderr}");
}

#[test]
fn a_killed_orchestrator_leaves_a_readable_log_and_no_orphan_node() {
    let out = out_file("orchestrator-killed");
    // A temporary directory of its own: a run of another test, started meanwhile, would sweep
    // the killed run's folder before this test looks for it.
    let tmp = scratch().join("orchestrator-killed-tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let entries = || -> Vec<String> {
        std::fs::read_dir(&tmp).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect()
    };
    let mut run = cosim().env("TMPDIR", &tmp).args(endless_string(&out)).spawn().unwrap();
    let node = first_child(run.id());
    std::thread::sleep(Duration::from_millis(800));
    run.kill().unwrap();
    run.wait().unwrap();
    assert_exits(node, Duration::from_secs(2), "the membrane node of a killed orchestrator");
    // No summary, maybe a torn last chunk: a streaming reader still gets every flushed step.
    let bytes = std::fs::read(&out).unwrap();
    let mut n = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        match m {
            Ok(m) if m.channel.topic == "/membrane/state" => {
                MembraneStateMsg::decode(m.data.as_ref()).expect("every flushed state decodes");
                n += 1;
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    assert!(n > 10, "only {n} states survived the kill");
    // The killed run could not remove its folder; the next run does.
    let dead = format!("cosim-{}-", run.id());
    assert!(entries().iter().any(|e| e.starts_with(&dead)), "no folder of the killed run");
    let next = cosim()
        .env("TMPDIR", &tmp)
        .args(["run", "string", "--quiet", "--set", "time.t_end=0.01", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(next.status.success(), "{}", String::from_utf8_lossy(&next.stderr));
    let left: Vec<String> = entries().into_iter().filter(|e| e.starts_with(&dead)).collect();
    assert!(left.is_empty(), "the next run left the killed run's {left:?}");
}

#[test]
fn a_fluid_run_logs_particles_that_decode_and_keep_their_count() {
    let out = out_file("fluid");
    run_ok(&[
        "run",
        "dam-break",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "time.t_end=0.02",
        "--set",
        "output.every=5",
    ]);
    let msgs = messages(&out);
    assert!(
        msgs.iter().any(|(t, _, _)| t == "/fluid/diagnostics"),
        "no fluid diagnostics"
    );
    assert!(
        !msgs.iter().any(|(t, _, _)| t.starts_with("/membrane")),
        "membrane.solver = none starts no membrane"
    );
    let clouds: Vec<foxglove::messages::PointCloud> = msgs
        .iter()
        .filter(|(t, _, _)| t == "/fluid/particles")
        .map(|(_, _, d)| foxglove::messages::PointCloud::decode(d.as_slice()).expect("PointCloud decodes"))
        .collect();
    assert_eq!(clouds.len(), 1 + 20 / 5, "particles at step 0 and every 5th step");
    let names: Vec<&str> = clouds[0].fields.iter().map(|f| f.name.as_str()).collect();
    for f in ["x", "y", "vx", "vy", "p", "kind", "id"] {
        assert!(names.contains(&f), "field {f} missing: {names:?}");
    }
    let stride = clouds[0].point_stride as usize;
    let count = clouds[0].data.len() / stride;
    assert!(
        clouds.iter().all(|c| c.data.len() / stride == count),
        "the particle count changed"
    );
    // ids are a permutation of 0..count and kinds include fluid, wall and dummy
    let id_off = clouds[0].fields.iter().find(|f| f.name == "id").unwrap().offset as usize;
    let kind_off = clouds[0].fields.iter().find(|f| f.name == "kind").unwrap().offset as usize;
    let last = clouds.last().unwrap();
    let mut ids: Vec<u32> = (0..count)
        .map(|i| {
            u32::from_le_bytes(
                last.data[i * stride + id_off..i * stride + id_off + 4]
                    .try_into()
                    .unwrap(),
            )
        })
        .collect();
    ids.sort_unstable();
    assert!(ids.iter().enumerate().all(|(i, &id)| id as usize == i));
    let kinds: std::collections::BTreeSet<u8> = (0..count).map(|i| last.data[i * stride + kind_off]).collect();
    assert!(
        kinds.contains(&0) && kinds.contains(&1) && kinds.contains(&2),
        "{kinds:?}"
    );
}

#[test]
fn a_fluid_failure_names_the_node_step_and_limit() {
    let out = out_file("fluid-courant");
    // a fixed step that the falling column will outgrow: the node must stop with the limit, not NaN
    let stderr = run_fails(&[
        "run",
        "dam-break",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "fluid.adaptive_dt=false",
        "--set",
        "time.dt=5e-4",
        "--set",
        "time.t_end=0.3",
    ]);
    assert!(
        stderr.contains("fluid node failed at step") && stderr.contains("Courant"),
        "{stderr}"
    );
}

/// Ctrl-Z, then `fg`: a stopped and continued orchestrator, node (built-in or on the Python
/// SDK) or whole process group carries on, with the numbers of a run nobody stopped (an
/// interrupted wait is no failure).
#[test]
fn a_stopped_and_continued_run_carries_on_with_the_same_numbers() {
    use std::os::unix::process::CommandExt;
    let glass = |out: &Path| {
        let out = out.to_str().unwrap().to_string();
        ["run", "glass", "--quiet", "--set", "time.t_end=4", "--out"].map(String::from).into_iter().chain([out]).collect::<Vec<_>>()
    };
    let reference = out_file("stopped-reference");
    run_ok(&glass(&reference).iter().map(String::as_str).collect::<Vec<_>>());
    let physics = |path: &Path| -> Vec<(String, u64, Vec<u8>)> {
        let state = ["/membrane/state", "/fluid/particles", "/fluid/loads", "/fluid/returned"];
        messages(path).into_iter().filter(|m| state.contains(&m.0.as_str())).collect()
    };
    let want = physics(&reference);
    assert!(want.len() > 100, "{}", want.len());
    let signal = |sig: &str, target: &str| {
        let ok = std::process::Command::new("kill").args([sig, "--", target]).status().unwrap().success();
        assert!(ok, "kill {sig} {target}");
    };
    // The Python dmf-exact gives the built-in solver's bits: the same reference holds for it.
    let python = format!(
        "membrane.command=[\"{}\", \"{}\"]",
        python_exe().display(),
        repo_root().join("examples/python/membrane_dmf.py").display()
    );
    // A whole process group stopped for longer than `run.timeout` (Ctrl-Z, coffee, fg) is no
    // silent node: every process was stopped alike.
    let long = "process group for longer than run.timeout";
    for who in ["orchestrator", "membrane node", "process group", "python membrane node", long] {
        let out = out_file(&format!("stopped-{}", who.replace(' ', "-")));
        let mut args = glass(&out);
        if who.starts_with("python") {
            args.extend(["--set".to_string(), python.clone()]);
        }
        if who == long {
            args.extend(["--set".to_string(), "run.timeout=1".to_string()]);
        }
        let run = cosim().args(args).process_group(0).stderr(Stdio::piped()).spawn().unwrap();
        let node = first_child(run.id());
        std::thread::sleep(Duration::from_millis(500));
        assert!(alive(run.id()), "{who}: the run ended before it could be stopped");
        let target = match who {
            "orchestrator" => run.id().to_string(),
            "membrane node" | "python membrane node" => node.to_string(),
            _ => format!("-{}", run.id()),
        };
        signal("-STOP", &target);
        std::thread::sleep(Duration::from_millis(if who == long { 3000 } else { 1500 }));
        signal("-CONT", &target);
        let end = run.wait_with_output().unwrap();
        assert!(end.status.success(), "{who}: {}", String::from_utf8_lossy(&end.stderr));
        assert!(physics(&out) == want, "{who}: the stopped run's states differ from the reference's");
    }
}

/// Ctrl-C (SIGINT to the process group, as a terminal sends it) or SIGTERM to cosim: the run
/// stops after the step under way, the nodes (built-in, or on the Python SDK) finish, the log is complete (its summary section
/// and `/run/summary`), the exit code is the shell's for the signal, and nothing is left.
#[test]
fn a_signal_stops_the_run_cleanly_with_a_complete_log() {
    use std::os::unix::process::CommandExt;
    let python = format!(
        "membrane.command=[\"{}\", \"{}\"]",
        python_exe().display(),
        repo_root().join("examples/python/membrane_dmf.py").display()
    );
    for (signal, target_group, code, outside) in [("-INT", true, 130, false), ("-TERM", false, 143, false), ("-INT", true, 130, true)] {
        let out = out_file(&format!("signalled{signal}{}", if outside { "-python" } else { "" }));
        let mut args: Vec<String> = endless_string(&out).map(String::from).to_vec();
        if outside {
            args.extend(["--set".to_string(), python.clone()]);
        }
        let run = cosim()
            .args(args)
            .process_group(0)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let node = first_child(run.id());
        std::thread::sleep(Duration::from_millis(500));
        let target = if target_group { format!("-{}", run.id()) } else { run.id().to_string() };
        assert!(std::process::Command::new("kill").args([signal, "--", &target]).status().unwrap().success());
        let pid = run.id();
        let end = run.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&end.stderr);
        assert_eq!(end.status.code(), Some(code), "{signal}: {stderr}");
        assert!(stderr.contains("stopped by SIG") && stderr.contains(out.to_str().unwrap()), "{stderr}");
        assert!(!alive(node), "{signal}: the node outlived the run");
        let bytes = std::fs::read(&out).unwrap();
        let summary = mcap::Summary::read(&bytes).expect("the log reads").expect("the log has its summary section");
        assert!(summary.stats.is_some_and(|s| s.message_count > 0), "{signal}");
        let ran = decode::<RunSummaryMsg>(&out, "/run/summary");
        assert_eq!(ran.len(), 1, "{signal}: /run/summary");
        let last = decode::<MembraneStateMsg>(&out, "/membrane/state").last().unwrap().step;
        let name = if signal == "-INT" { "SIGINT" } else { "SIGTERM" };
        assert!(ran[0].interrupted && ran[0].stopped_by == name, "{signal}: {:?}", ran[0]);
        // `string` logs every 10th step: the stopped step is at most 9 past the last logged.
        assert!((last..last + 10).contains(&ran[0].steps), "{signal}: step {} vs {last}", ran[0].steps);
        assert!(ran[0].steps < ran[0].steps_planned, "{signal}: {:?}", ran[0]);
        // This run's own folder (named after its pid: other tests run beside this one).
        let own = format!("cosim-{pid}-");
        let left: Vec<String> = cosim_temp_entries().into_iter().filter(|e| e.contains(&own)).collect();
        assert!(left.is_empty(), "{signal}: left behind: {left:?}");
    }
}
