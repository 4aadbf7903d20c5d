//! The membrane pump (`pump`): the real process set with rigid valves hinged on the membrane.
mod common;
use common::*;

#[derive(Clone, PartialEq, prost::Message)]
struct FluxMsg {
    #[prost(uint32, tag = "2")]
    period: u32,
    #[prost(double, tag = "3")]
    area: f64,
}

#[derive(Clone, PartialEq, prost::Message)]
struct MarkedMsg {
    #[prost(double, tag = "1")]
    t: f64,
    #[prost(uint64, tag = "2")]
    step: u64,
    #[prost(uint32, repeated, tag = "3")]
    id: Vec<u32>,
    #[prost(double, repeated, tag = "4")]
    x: Vec<f64>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct DiagMsg {
    #[prost(double, tag = "1")]
    t: f64,
    #[prost(uint64, tag = "2")]
    step: u64,
    #[prost(double, repeated, tag = "25")]
    valve_angles: Vec<f64>,
}

/// The seats the valves close against (the scene's `fluid.walls` steps): `[x0, x1, top]`.
const SEATS: [[f64; 3]; 2] = [[0.375, 0.475, 0.175], [1.375, 1.475, 0.175]];

#[test]
fn the_pump_pumps_regularly_and_without_valves_it_does_not() {
    let with = out_file("pump");
    // ten periods: a standard deviation over fewer is too rough an estimate to judge by
    let periods = 10;
    run_ok(&[
        "run",
        "pump",
        "--quiet",
        "--set",
        &format!("time.t_end={}", 2 * periods),
        "--out",
        with.to_str().unwrap(),
    ]);
    let flux: Vec<f64> = decode::<FluxMsg>(&with, "/fluid/flux").iter().map(|f| f.area).collect();
    assert_eq!(flux.len(), periods, "{flux:?}");
    // one fluid particle is 6.25e-4 of area: every period moves a net 20 or more in +x
    let particle = 6.25e-4;
    assert!(flux.iter().all(|&f| f > 20.0 * particle), "flux per period {flux:?}");
    // after the start-up (the valves start shut): the mean flux is well above its
    // period-to-period scatter (sample std; 11.4 over periods 2-10 at the scene's dt = 0.0025;
    // the valves as long as the channel is high gave 1.4, docs/pump.md), and it is the
    // converged flux: within 20 % of 0.0654, the mean of periods 2-10 at dt = 0.00125 (the
    // scene's step pumps 0.0604; dt = 0.01 pumped 0.0291, docs/studies.md)
    let rest = &flux[1..];
    let mean = rest.iter().sum::<f64>() / rest.len() as f64;
    let std = (rest.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / (rest.len() - 1) as f64).sqrt();
    assert!(
        (mean - 0.0654).abs() < 0.2 * 0.0654,
        "mean flux of periods 2..{periods}: {mean}: {flux:?}"
    );
    assert!(
        mean > 3.0 * std,
        "mean flux of periods 2..{periods} {mean} against its std {std}: {flux:?}"
    );
    // after the first, each period's stroke opens each valve (past 0.5 rad) and its back-flow
    // brings it back towards its stop: on average over the periods to within 0.15 rad (the
    // valves as long as the channel, which the back-flow could not shut, stayed 0.3-0.6 rad
    // open); a single period may stop short (0.13-0.38 rad seen, docs/pump.md)
    let diags: Vec<DiagMsg> = decode(&with, "/fluid/diagnostics");
    for v in 0..2 {
        let mut lows = Vec::new();
        for period in 1..periods {
            let (t0, t1) = (2.0 * period as f64, 2.0 * (period + 1) as f64);
            let angles: Vec<f64> = diags
                .iter()
                .filter(|d| d.t >= t0 && d.t < t1)
                .map(|d| d.valve_angles[v])
                .collect();
            let (lo, hi) = angles
                .iter()
                .fold((f64::MAX, f64::MIN), |(lo, hi), &a| (lo.min(a), hi.max(a)));
            assert!(hi > 0.5, "period {}: valve {v} opens only to {hi}", period + 1);
            lows.push(lo);
        }
        let mean_low = lows.iter().sum::<f64>() / lows.len() as f64;
        assert!(
            mean_low < 0.15,
            "valve {v} comes back on average only to {mean_low} rad: {lows:?}"
        );
    }
    let marked: Vec<MarkedMsg> = decode(&with, "/fluid/marked");
    // displacement over the first 12 time units, unwrapped through the period of 2 snapshot
    // by snapshot (a quarter time unit apart: far less than half a period at these speeds,
    // while over the whole window the mean flow carries a particle more than half a period)
    let window: Vec<&MarkedMsg> = marked.iter().filter(|m| m.t <= 12.0 + 1e-9).collect();
    let (first, last) = (window[0], window[window.len() - 1]);
    assert_eq!(first.id, last.id);
    assert!(first.id.len() >= 10, "a column of marked particles: {}", first.id.len());
    assert!(window.windows(2).all(|w| w[0].id == w[1].id), "the same particles in every snapshot");
    let wrap = |d: f64| d - 2.0 * (d / 2.0).round();
    let moved: f64 = (0..first.x.len())
        .map(|i| window.windows(2).map(|w| wrap(w[1].x[i] - w[0].x[i])).sum::<f64>())
        .sum::<f64>()
        / first.x.len() as f64;
    assert!(moved > 0.0, "the marked particles drift in +x: {moved}");

    let without = out_file("pump-no-valves");
    run_ok(&[
        "run",
        "pump",
        "--quiet",
        "--set",
        "time.t_end=10",
        "--set",
        "fluid.valves=[]",
        "--out",
        without.to_str().unwrap(),
    ]);
    let bare: Vec<f64> = decode::<FluxMsg>(&without, "/fluid/flux")
        .iter()
        .map(|f| f.area)
        .collect();
    assert_eq!(bare.len(), 5);
    // the mean of periods 2-5: one period alone scatters by about 0.005, near a tenth of the
    // valved flux
    let bare_mean = bare[1..].iter().sum::<f64>() / 4.0;
    assert!(
        bare_mean.abs() < 0.1 * mean,
        "without valves the net flux is near zero: {bare:?} (mean of periods 2-5 {bare_mean}) against {mean}"
    );
}

#[test]
fn no_fluid_crosses_the_membrane_or_a_valve_and_the_angles_keep_to_their_stops() {
    let out = out_file("pump-walls");
    run_ok(&[
        "run",
        "pump",
        "--quiet",
        "--set",
        "time.t_end=3",
        "--set",
        "output.every=25",
        "--out",
        out.to_str().unwrap(),
    ]);
    let states: Vec<MembraneStateMsg> = decode(&out, "/membrane/state");
    let v0 = states[0].volume;
    assert!(
        states.iter().all(|s| ((s.volume - v0) / v0).abs() < 1e-10),
        "volume conserved"
    );
    let diags: Vec<DiagMsg> = decode(&out, "/fluid/diagnostics");
    for d in &diags {
        assert_eq!(d.valve_angles.len(), 2);
        assert!(
            d.valve_angles.iter().all(|a| (0.0..=1.2).contains(a)),
            "step {}: {:?}",
            d.step,
            d.valve_angles
        );
    }
    assert!(
        diags.iter().any(|d| d.valve_angles.iter().any(|&a| a > 0.1)),
        "the valves open"
    );
    let l0 = 0.025;
    let snaps: Vec<Vec<(f64, f64, u8)>> = messages(&out)
        .into_iter()
        .filter(|(t, _, _)| t == "/fluid/particles")
        .map(|(_, _, d)| {
            point_cloud(&d)
                .into_iter()
                .map(|p| (p.x, p.y, p.kind))
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(snaps.len() >= 10);
    for (k, snap) in snaps.iter().enumerate() {
        let rigid: Vec<(f64, f64)> = snap.iter().filter(|p| p.2 == 3).map(|p| (p.0, p.1)).collect();
        let membrane: Vec<(f64, f64)> = snap.iter().filter(|p| p.2 == 4).map(|p| (p.0, p.1)).collect();
        assert_eq!(rigid.len(), 2 * 2 * 8, "the valves keep their particles");
        for &(x, y, kind) in snap.iter().filter(|p| p.2 == 0) {
            // below the membrane: under the membrane particle of its column
            let col = membrane
                .iter()
                .min_by(|a, b| (a.0 - x).abs().total_cmp(&(b.0 - x).abs()))
                .unwrap();
            assert!(
                y < col.1,
                "snapshot {k}: fluid particle ({x}, {y}) above the membrane at {col:?}"
            );
            assert!(y > 0.0 && kind == 0, "snapshot {k}: fluid below the floor");
            assert!(
                !SEATS.iter().any(|s| x > s[0] && x < s[1] && y < s[2]),
                "snapshot {k}: fluid particle ({x}, {y}) inside a seat"
            );
            // not inside a valve: no closer to a rod particle than a quarter spacing
            let near = rigid.iter().map(|r| (r.0 - x).hypot(r.1 - y)).fold(f64::MAX, f64::min);
            assert!(
                near > 0.25 * l0,
                "snapshot {k}: fluid particle ({x}, {y}) inside a valve ({near})"
            );
        }
    }
}
