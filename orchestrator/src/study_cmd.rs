//! `cosim study`: the command's arguments to the library's [`cosim::study`], and what it prints.

use cosim::study;
use cosim::Error;
use std::path::PathBuf;
use std::process::ExitCode;

pub struct Args {
    pub study: Option<String>,
    pub list: bool,
    pub print: bool,
    pub dry_run: bool,
    pub jobs: usize,
    pub out: Option<PathBuf>,
    pub keep_logs: bool,
    pub plan: Option<PathBuf>,
    pub collect: Option<PathBuf>,
    pub run_point: Option<PathBuf>,
}

pub fn main(a: Args) -> Result<ExitCode, Error> {
    let exe = std::env::current_exe().map_err(|e| Error::io(format!("cannot find this executable: {e}")))?;
    if a.list {
        for (name, title) in study::list()? {
            println!("{name:16} {title}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(dir) = a.run_point {
        cosim::stop::install().map_err(|e| Error::io(format!("cannot catch signals: {e}")))?;
        let r = study::run::run_point(&exe, &dir, a.keep_logs)?;
        println!("{}: {}, wall {:.2} s, CPU {:.2} s", dir.display(), r.status, r.wall_seconds, r.cpu_seconds);
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(dir) = a.collect {
        let name = a.study.as_deref().map_or_else(|| "study".to_string(), cosim::scenes::stem);
        let o = study::collect(&dir, a.out.as_deref().unwrap_or(&dir), &name)?;
        summary(&o);
        return Ok(code(&o));
    }
    let arg = a.study.unwrap_or_default();
    if a.print {
        print!("{}", study::resolve(&arg)?.2);
        return Ok(ExitCode::SUCCESS);
    }
    let r = study::load(&arg)?;
    if a.dry_run {
        for p in &r.points {
            let keys: Vec<String> = p.keys.iter().map(|(k, v)| format!("{k}={v}")).collect();
            println!("{} {}", p.id, keys.join(" "));
        }
        println!("{}: {} points, {} metrics", r.source, r.points.len(), r.study.metrics.len());
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(dir) = a.plan {
        let jobs = study::plan::write(&dir, &r.text, &r.study, &r.points, &exe)?;
        println!(
            "{}: {} jobs in {} (listed in {}); run each job's run.sh, then `cosim study --collect {}`",
            r.source,
            jobs.len(),
            dir.display(),
            dir.join(study::plan::JOBS_FILE).display(),
            dir.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    cosim::stop::install().map_err(|e| Error::io(format!("cannot catch signals: {e}")))?;
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("study-{}", cosim::scenes::stem(&arg))));
    let options = study::Options {
        out,
        jobs: a.jobs,
        keep_logs: a.keep_logs,
        exe,
    };
    let o = study::run_study(&r, &options, &mut |l| println!("{l}"))?;
    println!("{} run, {} reused", o.run, o.reused);
    summary(&o);
    Ok(code(&o))
}

fn summary(o: &study::Outcome) {
    println!(
        "{} points ({} failed); CSV {}, PNG {}",
        o.points,
        o.failed,
        o.csv.display(),
        o.png.display()
    );
    println!("Pareto front of the first metric (error, wall s, point), fastest first:");
    for (e, w, keys) in &o.front {
        println!("  {e:.4e} {w:8.2} s  {keys}");
    }
}

/// 1 if a point failed (its row says why), else 0.
fn code(o: &study::Outcome) -> ExitCode {
    if o.failed > 0 {
        ExitCode::from(cosim::FAILED)
    } else {
        ExitCode::SUCCESS
    }
}
