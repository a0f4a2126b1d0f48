//! The report of a run: one self-contained page within its size budget whose animation data
//! draws the arm where the run put it, and the GIF of the same animation.

mod common;

use boomdyn::analysis::CylinderModel;
use boomdyn::io::report::{Animation, Report};
use boomdyn::study::modes::modes;
use boomdyn::study::preset;
use boomdyn::study::run::{compare, run};
use common::{max_difference, preset_until};
use serde_json::Value;

/// The animation data embedded in a page.
fn embedded(html: &str) -> Value {
    let start = html
        .find("<script type=\"application/json\" id=\"boomdyn-data\">")
        .expect("the data element")
        + "<script type=\"application/json\" id=\"boomdyn-data\">".len();
    let len = html[start..].find("</script>").expect("its end");
    serde_json::from_str(&html[start..start + len]).expect("the data is JSON")
}

/// Nothing the page would fetch: no external script, style, image or font, and no address
/// but the SVG namespace of the inline figures.
fn assert_self_contained(html: &str) {
    for needle in ["src=", "<link", "@import", "url(", "<iframe", "<img"] {
        assert!(!html.contains(needle), "the page contains {needle:?}");
    }
    let without_namespace = html.replace("xmlns=\"http://www.w3.org/2000/svg\"", "");
    for needle in ["http:", "https:", "//cdn"] {
        assert!(
            !without_namespace.contains(needle),
            "the page contains {needle:?}"
        );
    }
    assert_eq!(
        html.matches("<script").count(),
        2,
        "the data and the one script"
    );
}

/// The 12.5 s luffing manoeuvre: a page under 3 MB that fetches nothing, with its summary
/// tables, figures and scenario, whose every frame puts the platform where the run recorded
/// it (to 0.1 mm; the stored angles are rounded to 1 urad), and whose default magnification draws the
/// largest deflection as 5 % of its boom (two significant digits).
#[test]
fn luffing_report_is_self_contained_under_3_mb_and_draws_the_recorded_platform() {
    let scenario = preset("luffing").unwrap();
    assert_eq!(scenario.time.t_end, 12.5);
    let outcome = run(&scenario, "luffing", &mut boomdyn::study::run::quiet).unwrap();
    let report = Report::run(&outcome, "preset \"luffing\"")
        .unwrap()
        .with_summary(&outcome.metrics)
        .unwrap();
    let html = report.html();
    assert!(html.len() < 3_000_000, "{} bytes", html.len());
    assert_self_contained(&html);
    assert!(html.contains("<h2>Summary</h2>") && html.contains("platform_max_deviation_m"));
    assert_eq!(html.matches("<figure class=\"plot\">").count(), 2);
    assert!(html.contains("manoeuvre.cylinders"), "the scenario as run");
    let data = embedded(&html);
    let times: Vec<f64> = data["time"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!((50..=1250).contains(&times.len()), "{} frames", times.len());
    assert_eq!(times.last().copied(), Some(12.5));
    let r = &outcome.run.results;
    let animation: &Animation = &report.animation;
    let main = animation.panels[0]
        .tracks
        .iter()
        .find(|t| !t.ghost)
        .unwrap();
    assert_eq!(main.frames, times.len());
    let platform = animation.points_per_frame() - 1;
    let (mut drawn, mut recorded) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()]);
    for (k, t) in times.iter().enumerate() {
        let i = r.time.iter().position(|s| (s - t).abs() < 1e-9).unwrap();
        let p = animation.point(main, k, 1.0, platform);
        drawn[0].push(p[0]);
        drawn[1].push(p[1]);
        recorded[0].push(r.platform.x[i]);
        recorded[1].push(r.platform.y[i]);
    }
    for axis in 0..2 {
        let error = max_difference(&drawn[axis], &recorded[axis]);
        assert!(
            error < 1e-4,
            "axis {axis}: drawn platform {error} m from the recorded one"
        );
    }
    let scale = animation.default_scale;
    assert!(scale > 10.0, "{scale}");
    let largest = largest_relative_deflection(animation);
    assert!(
        (scale * largest - 0.05).abs() < 0.05 * 0.05 + 1e-9,
        "scale {scale} draws the largest deflection as {} of its boom",
        scale * largest
    );
}

/// max over frames and booms of |d| / l of the non-ghost tracks.
fn largest_relative_deflection(a: &Animation) -> f64 {
    let points = a.points_per_frame();
    let mut largest: f64 = 0.0;
    for track in a.panels.iter().flat_map(|p| &p.tracks) {
        for frame in track.deflection.chunks_exact(2 * points) {
            for (k, l) in a.boom_lengths.iter().enumerate() {
                for p in 0..a.points_per_boom {
                    let i = 2 * (k * a.points_per_boom + p);
                    let d = (frame[i] as f64).hypot(frame[i + 1] as f64) * track.deflection_unit;
                    largest = largest.max(d / l);
                }
            }
        }
    }
    largest
}

/// The GIF of `compare` on `hold` has a frame per 80 ms of the run and the arm moves in it:
/// frames differ.
#[test]
fn compare_gif_has_many_frames_and_they_differ() {
    let scenario = preset_until("hold", 0.5);
    let comparison = compare(&scenario, "hold", &mut boomdyn::study::run::quiet).unwrap();
    let report = Report::compare(&comparison, "hold").unwrap();
    let html = report.html();
    assert_self_contained(&html);
    let dir = std::env::temp_dir().join(format!("boomdyn-report-gif-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("hold.gif");
    report.write_gif(&path).unwrap();
    let file = std::fs::File::open(&path).unwrap();
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(file).unwrap();
    let mut frames: Vec<Vec<u8>> = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert_eq!((frame.width, frame.height), (640, 400));
        frames.push(frame.buffer.to_vec());
    }
    std::fs::remove_dir_all(&dir).unwrap();
    // 0.5 s at 12.5 frames per second, both ends included.
    assert_eq!(frames.len(), 7);
    let differing = frames.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(
        differing >= 5,
        "only {differing} of 6 consecutive pairs differ"
    );
}

/// The modes page: one panel per mode asked for, labelled with its frequency and damping, the
/// arm at rest as a ghost.
#[test]
fn modes_report_has_a_labelled_panel_per_mode() {
    let scenario = preset("hold").unwrap();
    let analysis = modes(&scenario, "hold", None, CylinderModel::Locked).unwrap();
    let report = Report::modes(&scenario, "hold", &analysis, 3);
    let html = report.html();
    assert_self_contained(&html);
    let data = embedded(&html);
    let panels = data["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 3);
    for (p, m) in panels.iter().zip(&analysis.modes) {
        let f = m.frequency_hz.unwrap();
        assert!(
            p["title"].as_str().unwrap().contains(&format!("{f:.3} Hz")),
            "{}",
            p["title"]
        );
        assert_eq!(p["oscillation"]["frequency_hz"].as_f64(), Some(f));
        assert_eq!(p["tracks"][0]["ghost"], true);
    }
}
