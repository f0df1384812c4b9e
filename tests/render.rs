//! Issue 12, "See the insertion": offscreen frames of an episode show the peg where the
//! physics has it and change where it moves; `pegrl render` writes GIF, PNG and frame
//! folders; without EGL it says what to install; the trace plot is drawn.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::Vector3;
use pegrl::sim::PegInHoleEnv;
use pegrl::sim::render::{Frame, SceneRenderer, Shot, View};
use pegrl::sim::scripted::{ScriptParams, ScriptedPolicy};
use pegrl::study::media::{FilmOptions, Output, film_episode};
use pegrl::study::trace::trace_episode;
use pegrl::study::trace_plot::{TracePlotInfo, plot_trace};
use pegrl::{Environment, Policy};

use crate::sim_models::task;

const W: usize = 320;
const H: usize = 240;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pegrl-render-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn pixel(f: &Frame, x: usize, y: usize) -> [u8; 3] {
    let i = 3 * (y * f.width + x);
    [f.rgb[i], f.rgb[i + 1], f.rgb[i + 2]]
}

/// The peg's lit orange (`scene.rs`: rgba 1 0.5 0.05): red high, green about half of it, little
/// blue. The arm (grey), the hole (blue), the table (r 0.6 g 0.5 b 0.4) and the sky do not pass.
fn is_peg(p: [u8; 3]) -> bool {
    let [r, g, b] = p.map(f64::from);
    r > 120.0 && g > 0.3 * r && g < 0.75 * r && b < 0.35 * r
}

/// Centroid (pixels) and count of the peg-coloured pixels.
fn peg_pixels(f: &Frame) -> ((f64, f64), usize) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0);
    for y in 0..f.height {
        for x in 0..f.width {
            if is_peg(pixel(f, x, y)) {
                sx += x as f64;
                sy += y as f64;
                n += 1;
            }
        }
    }
    ((sx / n.max(1) as f64, sy / n.max(1) as f64), n)
}

/// Mean absolute difference of two frames over the pixels where `inside` holds.
fn mean_diff(a: &Frame, b: &Frame, inside: impl Fn(usize, usize) -> bool) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for y in 0..a.height {
        for x in 0..a.width {
            if inside(x, y) {
                let (p, q) = (pixel(a, x, y), pixel(b, x, y));
                sum += (0..3)
                    .map(|c| (f64::from(p[c]) - f64::from(q[c])).abs())
                    .sum::<f64>();
                n += 3;
            }
        }
    }
    sum / n.max(1) as f64
}

/// The state of the peg in one frame: the frame, its axis midpoint projected, and the
/// projected box around its axis (pixels: x0, y0, x1, y1).
struct Shot1 {
    frame: Frame,
    centre: (f64, f64),
    bbox: (f64, f64, f64, f64),
}

fn shoot(renderer: &mut SceneRenderer, env: &mut PegInHoleEnv) -> Shot1 {
    let physics = env.physics_mut();
    let (tip, top) = (physics.tip_position(), physics.ft_position());
    let project = |r: &SceneRenderer, p: &mut pegrl::sim::physics::Physics, v: Vector3<f64>| {
        r.project(p, &v).expect("the peg is in front of the camera")
    };
    let centre = project(renderer, physics, 0.5 * (tip + top));
    let (a, b) = (
        project(renderer, physics, tip),
        project(renderer, physics, top),
    );
    // Half the peg's 20 mm width in pixels, from the projected length of its 80 mm axis.
    let half = 0.125 * ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt() + 2.0;
    let bbox = (
        a.0.min(b.0) - half,
        a.1.min(b.1) - half,
        a.0.max(b.0) + half,
        a.1.max(b.1) + half,
    );
    let frame = renderer.frame(physics, &[]).unwrap();
    Shot1 {
        frame,
        centre,
        bbox,
    }
}

#[test]
fn frames_show_the_peg_where_the_physics_has_it_and_change_where_it_moves() {
    let task = task();
    let mut env = PegInHoleEnv::by_name("ur5e", task.clone()).unwrap();
    let mut policy = ScriptedPolicy::new(&task, ScriptParams::moment());
    let mut obs = env.reset_eval(1).unwrap();
    policy.begin_episode();
    let view = View::of(
        Shot::Close,
        env.hole_world(),
        Vector3::from(env.profile().mount_pos),
    );
    let mut renderer = SceneRenderer::new(env.physics_mut(), W, H, view).unwrap();
    let mut shots = vec![shoot(&mut renderer, &mut env)];
    for _ in 0..2 {
        for _ in 0..6 {
            obs = env.step(&policy.act(&obs)).observation;
        }
        shots.push(shoot(&mut renderer, &mut env));
    }
    for (k, s) in shots.iter().enumerate() {
        let f = &s.frame;
        assert_eq!((f.width, f.height, f.rgb.len()), (W, H, W * H * 3));
        // Not blank: many colours, and a spread of brightness.
        let distinct: std::collections::HashSet<[u8; 3]> =
            (0..W * H).map(|i| pixel(f, i % W, i / W)).collect();
        assert!(
            distinct.len() > 200,
            "frame {k}: {} colours",
            distinct.len()
        );
        let (centroid, n) = peg_pixels(f);
        assert!(n > 300, "frame {k}: only {n} peg-coloured pixels");
        // The peg is drawn where the physics puts it: the orange pixels sit on the projection
        // of the peg's axis (a few pixels for perspective and the wrist's overlap).
        let (dx, dy) = (centroid.0 - s.centre.0, centroid.1 - s.centre.1);
        assert!(
            dx.abs() < 4.0 && dy.abs() < 8.0,
            "frame {k}: peg pixels centred at {centroid:?}, its axis projects to {:?}",
            s.centre
        );
    }
    for k in 1..shots.len() {
        let (a, b) = (&shots[k - 1], &shots[k]);
        let moved = ((b.centre.0 - a.centre.0).powi(2) + (b.centre.1 - a.centre.1).powi(2)).sqrt();
        assert!(moved > 5.0, "step {k}: the peg moved only {moved:.1} px");
        let in_box = |bb: (f64, f64, f64, f64), x: usize, y: usize| {
            let (x, y) = (x as f64, y as f64);
            x >= bb.0 && x <= bb.2 && y >= bb.1 && y <= bb.3
        };
        let inside = |x, y| in_box(a.bbox, x, y) || in_box(b.bbox, x, y);
        let near = mean_diff(&a.frame, &b.frame, inside);
        // Below the peg's lowest pixel nothing moves: the block, the table, the floor.
        let floor = a.bbox.3.max(b.bbox.3) + 4.0;
        let still = mean_diff(&a.frame, &b.frame, |x, y| !inside(x, y) && y as f64 > floor);
        assert!(
            near > 10.0 && still < 0.5,
            "step {k}: mean difference {near:.2} where the peg moved, {still:.2} below it"
        );
    }
}

fn film(out: &Path, every: usize, frame: Option<usize>) -> pegrl::study::media::FilmSummary {
    let task = task();
    let mut env = PegInHoleEnv::by_name("panda", task.clone()).unwrap();
    let mut policy = ScriptedPolicy::new(&task, ScriptParams::moment());
    let opts = FilmOptions {
        width: 160,
        height: 120,
        shot: Shot::Wide,
        every,
        frame,
        title: "moment-guided search on panda, start 0".into(),
    };
    film_episode(
        &mut env,
        &mut policy,
        0,
        &opts,
        &Output::from_path(out).unwrap(),
    )
    .unwrap()
}

#[test]
fn render_writes_a_gif_a_png_and_a_folder_of_frames() {
    let dir = scratch("outputs");
    let gif_path = dir.join("episode.gif");
    let s = film(&gif_path, 10, None);
    assert!(s.outcome.is_some() && s.steps > 10, "{s:?}");
    // The reset, every 10th step, and the last step when it is not a multiple of 10.
    let expected = 1 + s.steps / 10 + usize::from(!s.steps.is_multiple_of(10));
    assert_eq!(s.frames, expected, "{s:?}");
    let mut decoder = gif::DecodeOptions::new();
    decoder.set_color_output(gif::ColorOutput::RGBA);
    let mut gif = decoder
        .read_info(std::fs::File::open(&gif_path).unwrap())
        .unwrap();
    let mut frames = Vec::new();
    while let Some(f) = gif.read_next_frame().unwrap() {
        assert_eq!((f.width, f.height), (160, 120));
        frames.push((f.delay, f.buffer.to_vec()));
    }
    assert_eq!(frames.len(), s.frames);
    assert!(
        frames[..frames.len() - 1].iter().all(|f| f.0 == 50),
        "10 steps at 20 Hz"
    );
    assert!(frames.last().unwrap().0 > 100, "the last frame is held");
    assert_ne!(frames[0].1, frames[frames.len() - 1].1, "the episode moves");

    let png_path = dir.join("step3.png");
    let s = film(&png_path, 1, Some(3));
    assert_eq!(s.frames, 1);
    let img = image::open(&png_path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (160, 120));

    let folder = dir.join("frames");
    let s = film(&folder, 5, None);
    let pngs = std::fs::read_dir(&folder).unwrap().count();
    assert_eq!(pngs, s.frames);
    assert!(folder.join("frame_0000.png").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn render_output_kind_comes_from_the_extension() {
    assert!(matches!(
        Output::from_path(Path::new("a.GIF")).unwrap(),
        Output::Gif(_)
    ));
    assert!(matches!(
        Output::from_path(Path::new("a.png")).unwrap(),
        Output::Png(_)
    ));
    assert!(matches!(
        Output::from_path(Path::new("frames")).unwrap(),
        Output::Folder(_)
    ));
    let err = Output::from_path(Path::new("a.mp4"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("a.mp4") && err.contains(".gif"), "{err}");
}

/// With no EGL vendor to load (glvnd finds none at this path), `pegrl render` fails in one
/// line that names the packages, with exit code 2 and no panic.
#[test]
fn render_without_egl_names_the_packages_and_exits_2() {
    let dir = scratch("no-egl");
    let out = Command::new(env!("CARGO_BIN_EXE_pegrl"))
        .args(["render", "--robot", "ur5e", "--policy", "moment", "--out"])
        .arg(dir.join("x.gif"))
        .env("__EGL_VENDOR_LIBRARY_FILENAMES", dir.join("none.json"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("EGL") && stderr.contains("apt-get install libegl1 libegl-mesa0"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn trace_plot_draws_one_figure_of_the_episode() {
    let task = task();
    let mut env = PegInHoleEnv::by_name("panda", task.clone()).unwrap();
    let mut policy = ScriptedPolicy::new(&task, ScriptParams::moment());
    let rows = trace_episode(&mut env, &mut policy, 0).unwrap();
    let dir = scratch("plot");
    let path = dir.join("trace.png");
    let info = TracePlotInfo::new("moment-guided search on panda, start 0".into(), &task);
    plot_trace(&path, &rows, &info).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1200, 1300));
    let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
    // The tip's path (blue), the force limit (red) and the clearance circle (green) are drawn.
    for (name, c) in [
        ("path", [31, 119, 180]),
        ("force limit", [214, 39, 40]),
        ("given goal and clearance", [30, 160, 50]),
    ] {
        assert!(count(c) > 200, "{name}: {} pixels", count(c));
    }
    let white = count([255, 255, 255]);
    assert!(white < img.pixels().count() * 95 / 100, "mostly blank");
    // An empty episode is an error, not a blank figure.
    assert!(plot_trace(&dir.join("empty.png"), &[], &info).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}
