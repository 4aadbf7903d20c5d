//! `cosim render`: a coupled run's log drawn to a PNG that shows the fluid and the membrane in
//! every panel; bad input is a clear message naming the file, exit code 2, never a panic.

use std::path::Path;

mod common;
use common::*;

/// The membrane line's colour in render.rs.
const MEMBRANE_LINE: [u8; 3] = [0, 90, 0];

/// (exit code, stdout, stderr) of `cosim render ARGS`, which must not panic.
fn render(args: &[&str]) -> (i32, String, String) {
    let out = cosim().arg("render").args(args).output().expect("cosim starts");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "cosim render panicked: {stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    (out.status.code().unwrap_or(-1), stdout, stderr)
}

/// Width, height and the RGB pixels of a PNG.
fn pixels(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let mut reader = png::Decoder::new(std::fs::File::open(path).expect("the PNG exists"))
        .read_info()
        .expect("the PNG decodes");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("the PNG's image decodes");
    let channels = info.color_type.samples();
    assert!(channels >= 3, "expected colour, got {:?}", info.color_type);
    let rgb = buf[..info.buffer_size()]
        .chunks_exact(channels)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    (info.width, info.height, rgb)
}

fn is_membrane(c: [u8; 3]) -> bool {
    c.iter().zip(MEMBRANE_LINE).all(|(&a, b)| a.abs_diff(b) <= 12)
}

/// Fluid particles are blue, light to dark with the pressure.
fn is_fluid(c: [u8; 3]) -> bool {
    let [r, g, b] = c.map(i32::from);
    b >= 150 && b - r >= 60 && b - g >= 30
}

#[test]
fn a_coupled_run_renders_fluid_and_membrane_in_every_panel() {
    let log = out_file("render-glass");
    let log_s = log.to_str().unwrap();
    run_ok(&["run", "glass", "--quiet", "--set", "time.t_end=0.05", "--out", log_s]);
    let png = log.with_extension("png");
    let png_s = png.to_str().unwrap();
    let (code, stdout, stderr) = render(&[
        log_s, "--out", png_s, "--width", "1200", "--height", "400", "--track", "0,5",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(stdout.lines().filter(|l| l.starts_with("t = ")).count(), 4, "{stdout}");
    assert!(stdout.contains("membrane at t = 0.0500"), "{stdout}");

    let (w, h, rgb) = pixels(&png);
    assert_eq!((w, h), (1200, 400));
    // four panels side by side: each quarter shows fluid and a membrane line
    for panel in 0..4 {
        let strip = |f: fn([u8; 3]) -> bool| {
            rgb.iter()
                .enumerate()
                .filter(|&(i, &c)| (i as u32 % w) * 4 / w == panel && f(c))
                .count()
        };
        let (membrane, fluid) = (strip(is_membrane), strip(is_fluid));
        assert!(membrane > 300, "panel {panel}: {membrane} membrane pixels");
        // (the panel's axes and pressure colour bar take a third of its 300 px width)
        assert!(fluid > 8_000, "panel {panel}: {fluid} fluid pixels");
    }

    let (code, stdout, stderr) = render(&[
        log_s, "--out", png_s, "--times", "0,0.05", "--width", "300", "--height", "200",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(stdout.lines().filter(|l| l.starts_with("t = ")).count(), 2, "{stdout}");
    assert_eq!(pixels(&png).0, 300);
}

#[test]
fn a_missing_file_is_named_with_exit_2() {
    let missing = out_file("render-missing").with_file_name("no-such-run.mcap");
    let m = missing.to_str().unwrap();
    let (code, _, stderr) = render(&[m, "--out", "/tmp/never.png"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains(m), "{stderr}");
}

#[test]
fn a_file_that_is_not_mcap_is_named_with_exit_2() {
    let file = out_file("render-not-mcap");
    std::fs::write(&file, "not an MCAP file\n").unwrap();
    let f = file.to_str().unwrap();
    let (code, _, stderr) = render(&[f]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains(f) && stderr.contains("MCAP"), "{stderr}");
}

#[test]
fn a_log_without_particles_or_membrane_is_named_with_exit_2() {
    let file = out_file("render-empty");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&file).unwrap())).unwrap();
    let channel = w.add_channel(0, "/other", "json", &Default::default()).unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence: 1,
        log_time: 0,
        publish_time: 0,
    };
    w.write_to_known_channel(&header, b"{}").unwrap();
    w.finish().unwrap();
    drop(w);
    let f = file.to_str().unwrap();
    let (code, _, stderr) = render(&[f]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains(f) && stderr.contains("/fluid/particles"), "{stderr}");
}

#[test]
fn an_animation_has_a_frame_per_taken_snapshot_at_the_frame_rate() {
    let log = out_file("render-animate");
    let log_s = log.to_str().unwrap();
    run_ok(&["run", "glass", "--quiet", "--set", "time.t_end=0.1", "--set", "output.particles_every=5", "--out", log_s]);
    let snapshots = messages(&log).iter().filter(|m| m.0 == "/fluid/particles").count();
    assert!(snapshots >= 5, "{snapshots}");
    let gif = log.with_extension("gif");
    let gif_s = gif.to_str().unwrap();
    let (code, stdout, stderr) = render(&[
        log_s, "--animate", gif_s, "--fps", "5", "--every", "2", "--width", "400", "--height", "300", "--track", "0",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(std::fs::File::open(&gif).unwrap()).expect("a GIF");
    assert_eq!((decoder.width(), decoder.height()), (400, 300));
    let mut delays = Vec::new();
    while let Some(frame) = decoder.read_next_frame().expect("a frame decodes") {
        delays.push(frame.delay);
    }
    assert_eq!(delays.len(), snapshots.div_ceil(2), "{stdout}");
    assert!(stdout.contains(&format!("{} frames at 5 per second, 400x300", delays.len())), "{stdout}");
    // 5 frames per second: 20 hundredths of a second each.
    assert!(delays.iter().all(|&d| d == 20), "{delays:?}");
    // --animate replaces the panels, and a frame rate it cannot show is refused.
    let (code, _, stderr) = render(&[log_s, "--animate", gif_s, "--times", "0"]);
    assert_eq!(code, 2, "{stderr}");
    let (code, _, stderr) = render(&[log_s, "--animate", gif_s, "--fps", "0"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--fps"), "{stderr}");
}
