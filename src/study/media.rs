//! `pegrl render`: one episode as pictures. Runs the episode through `trace.rs`, draws the
//! scene after the reset and after the chosen steps with `sim::render`, writes a caption
//! (who acts, step, force, the tip's height, the outcome) with plotters, and encodes the
//! frames: an animated GIF (the `gif` crate), one PNG, or a folder of PNG frames (`image`).

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use plotters::prelude::*;

use crate::env::{Outcome, Policy};
use crate::error::{Error, Result};
use crate::sim::PegInHoleEnv;
use crate::sim::render::{Frame, Marker, SceneRenderer, Shot, View};
use crate::study::plots::{fonts, plot_error};
use crate::study::trace::{self, TraceRow};

/// What `--out` names: decided by its extension.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    /// `*.gif`: the episode, animated.
    Gif(PathBuf),
    /// `*.png`: one frame.
    Png(PathBuf),
    /// A path without an extension (or an existing folder): `frame_0000.png`, … inside it.
    Folder(PathBuf),
}

impl Output {
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_lowercase);
        match ext.as_deref() {
            Some("gif") => Ok(Self::Gif(path.to_path_buf())),
            Some("png") => Ok(Self::Png(path.to_path_buf())),
            None => Ok(Self::Folder(path.to_path_buf())),
            _ if path.is_dir() => Ok(Self::Folder(path.to_path_buf())),
            Some(other) => Err(Error::Invalid(format!(
                "--out {}: unknown kind '.{other}' (use .gif, .png, or a folder for PNG frames)",
                path.display()
            ))),
        }
    }
}

/// How to film an episode.
#[derive(Debug, Clone)]
pub struct FilmOptions {
    pub width: usize,
    pub height: usize,
    pub shot: Shot,
    /// Film every n-th learning step (the reset and the last step always).
    pub every: usize,
    /// For a single PNG: the learning step to show (`None`: the last).
    pub frame: Option<usize>,
    /// First caption line: who acts on which arm.
    pub title: String,
}

/// What was filmed.
#[derive(Debug, Clone)]
pub struct FilmSummary {
    pub frames: usize,
    pub steps: usize,
    pub outcome: Option<Outcome>,
    pub seconds: f64,
}

/// Largest `every`: one frame per second of simulated time.
pub const MAX_EVERY: usize = 20;
/// GIF time per learning step (1/100 s): the environment's 20 Hz, i.e. real time.
const STEP_DELAY_CS: u16 = 5;
/// How long a GIF holds its last frame (1/100 s), so the outcome can be read.
const HOLD_LAST_CS: u16 = 150;
/// NeuQuant sampling for the GIF palette: 1 best … 30 fastest; 10 is the gif crate's default.
const GIF_SPEED: i32 = 10;
/// The caption's colours, given to the palette beside the first frame: an outcome line
/// appears only on the last frame.
const CAPTION_COLOURS: [RGBColor; 5] = [
    WHITE,
    SUCCESS_COLOUR,
    FAILURE_COLOUR,
    TIMEOUT_COLOUR,
    RGBColor(40, 40, 40),
];
const SUCCESS_COLOUR: RGBColor = RGBColor(90, 220, 90);
const FAILURE_COLOUR: RGBColor = RGBColor(255, 90, 80);
const TIMEOUT_COLOUR: RGBColor = RGBColor(255, 200, 60);
/// Given-goal marker: a green sphere on the top face (m).
const GOAL_MARKER_RADIUS: f64 = 0.0015;

/// One 256-colour palette for a whole GIF, learnt (NeuQuant) from its first frame and the
/// caption's colours: one palette instead of one per frame keeps colours steady from frame
/// to frame, makes the file smaller, and is learnt once (learning is most of the encoding
/// time: measured 90 ms of about 100 ms per 480×360 frame).
struct Palette(color_quant::NeuQuant);

impl Palette {
    fn learn(frame: &Frame) -> Self {
        let mut rgba: Vec<u8> = frame
            .rgb
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect();
        // Each caption colour as 1 % of the sample, so each gets a palette entry.
        let swatch = frame.width * frame.height / 100;
        for c in CAPTION_COLOURS {
            for _ in 0..swatch {
                rgba.extend_from_slice(&[c.0, c.1, c.2, 255]);
            }
        }
        Self(color_quant::NeuQuant::new(GIF_SPEED, 256, &rgba))
    }

    fn rgb(&self) -> Vec<u8> {
        self.0.color_map_rgb()
    }

    fn indices(&self, frame: &Frame) -> Vec<u8> {
        frame
            .rgb
            .chunks_exact(3)
            .map(|p| self.0.index_of(&[p[0], p[1], p[2], 255]) as u8)
            .collect()
    }
}

/// Where frames go as they are made.
enum Sink {
    /// The encoder opens on the first frame, whose palette it carries.
    Gif(Option<(gif::Encoder<BufWriter<File>>, Palette)>, PathBuf),
    Folder(PathBuf),
    /// A single PNG: the frame is kept and written at the end.
    Png(PathBuf, Option<Frame>),
}

fn io_error(path: &Path, source: std::io::Error) -> Error {
    Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn encode_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Invalid(format!("cannot write {}: {e}", path.display()))
}

impl Sink {
    fn open(out: &Output, width: usize, height: usize) -> Result<Self> {
        match out {
            Output::Gif(path) => {
                if width > usize::from(u16::MAX) || height > usize::from(u16::MAX) {
                    return Err(encode_error(
                        path,
                        "a GIF is at most 65535 pixels wide and high",
                    ));
                }
                Ok(Self::Gif(None, path.clone()))
            }
            Output::Png(path) => Ok(Self::Png(path.clone(), None)),
            Output::Folder(dir) => {
                std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
                Ok(Self::Folder(dir.clone()))
            }
        }
    }

    /// Take frame number `index`, shown for `delay_cs` in an animation.
    fn push(&mut self, index: usize, frame: Frame, delay_cs: u16) -> Result<()> {
        match self {
            Self::Gif(state, path) => {
                if state.is_none() {
                    *state = Some(open_gif(path, &frame)?);
                }
                let Some((enc, palette)) = state else {
                    unreachable!("opened above")
                };
                let f = gif::Frame {
                    width: frame.width as u16,
                    height: frame.height as u16,
                    buffer: palette.indices(&frame).into(),
                    delay: delay_cs,
                    ..gif::Frame::default()
                };
                enc.write_frame(&f).map_err(|e| encode_error(path, e))
            }
            Self::Folder(dir) => write_png(&dir.join(format!("frame_{index:04}.png")), &frame),
            Self::Png(_, kept) => {
                *kept = Some(frame);
                Ok(())
            }
        }
    }

    fn finish(self) -> Result<()> {
        match self {
            Self::Gif(Some((enc, _)), path) => enc
                .into_inner()
                .and_then(|mut w| std::io::Write::flush(&mut w))
                .map_err(|e| io_error(&path, e)),
            Self::Gif(None, path) => Err(encode_error(&path, "no frame was filmed")),
            Self::Folder(_) => Ok(()),
            Self::Png(path, Some(frame)) => write_png(&path, &frame),
            Self::Png(path, None) => Err(Error::Invalid(format!(
                "{}: the episode ended before the requested --frame",
                path.display()
            ))),
        }
    }
}

/// Create the GIF at `path` with the palette of its first frame, looping forever.
fn open_gif(path: &Path, first: &Frame) -> Result<(gif::Encoder<BufWriter<File>>, Palette)> {
    let palette = Palette::learn(first);
    let file = File::create(path).map_err(|e| io_error(path, e))?;
    let (w, h) = (first.width as u16, first.height as u16);
    let mut enc = gif::Encoder::new(BufWriter::new(file), w, h, &palette.rgb())
        .map_err(|e| encode_error(path, e))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .map_err(|e| encode_error(path, e))?;
    Ok((enc, palette))
}

/// Write `frame` as an 8-bit RGB PNG.
pub fn write_png(path: &Path, frame: &Frame) -> Result<()> {
    image::save_buffer(
        path,
        &frame.rgb,
        frame.width as u32,
        frame.height as u32,
        image::ColorType::Rgb8,
    )
    .map_err(|e| encode_error(path, e))
}

/// The caption's second line: step, force, the tip's height over the top face.
fn state_line(row: Option<&TraceRow>, env: &PegInHoleEnv) -> String {
    let (step, force) = row.map_or((0, 0.0), |r| (r.step, r.force.norm()));
    let z_mm = env.tip().z * 1e3;
    // Within 0.05 mm the tip rests on the face (it sinks that far into the soft contact).
    let height = if z_mm.abs() < 0.05 {
        "tip on the face".to_string()
    } else if z_mm > 0.0 {
        format!("tip {z_mm:.1} mm above the face")
    } else {
        format!("tip {:.1} mm below the face", -z_mm)
    };
    format!("step {step:>3}   |F| {force:5.1} N   {height}")
}

fn outcome_line(outcome: Outcome, step: usize, force_limit: f64) -> (String, RGBColor) {
    match outcome {
        Outcome::Success => (format!("inserted at step {step}"), SUCCESS_COLOUR),
        Outcome::Collision => (
            format!("collision at step {step} (link contact or |F| > {force_limit:.0} N)"),
            FAILURE_COLOUR,
        ),
        Outcome::Timeout => (
            format!("time limit at step {step}, not inserted"),
            TIMEOUT_COLOUR,
        ),
        Outcome::Unstable => (
            format!("simulation unstable at step {step}"),
            FAILURE_COLOUR,
        ),
    }
}

/// Draw `lines` (text, colour) on a dark band across the top of `frame`.
pub fn caption(frame: &mut Frame, lines: &[(String, RGBColor)]) -> Result<()> {
    fonts();
    let (w, h) = (frame.width as u32, frame.height as u32);
    let size = (h / 22).max(10);
    let line_height = size as i32 + size as i32 / 3;
    let band = line_height * lines.len() as i32 + size as i32 / 2;
    let here = Path::new("frame caption");
    let root = BitMapBackend::with_buffer(&mut frame.rgb, (w, h)).into_drawing_area();
    root.draw(&Rectangle::new(
        [(0, 0), (w as i32, band)],
        BLACK.mix(0.55).filled(),
    ))
    .map_err(|e| plot_error(here, e))?;
    for (i, (text, colour)) in lines.iter().enumerate() {
        let style = ("sans-serif", size).into_font().color(colour);
        root.draw(&Text::new(
            text.clone(),
            (size as i32 / 2, size as i32 / 4 + i as i32 * line_height),
            style,
        ))
        .map_err(|e| plot_error(here, e))?;
    }
    root.present().map_err(|e| plot_error(here, e))?;
    Ok(())
}

/// Whether the state after `row` (`None`: the reset) is filmed.
fn wanted(opts: &FilmOptions, out: &Output, row: Option<&TraceRow>) -> bool {
    let (step, last) = row.map_or((0, false), |r| (r.step, r.outcome.is_some()));
    match (out, opts.frame) {
        (Output::Png(_), Some(k)) => step == k,
        (Output::Png(_), None) => last,
        _ => last || step % opts.every.max(1) == 0,
    }
}

/// Render one frame of the current state, captioned.
fn film_frame(
    renderer: &mut SceneRenderer,
    env: &mut PegInHoleEnv,
    row: Option<&TraceRow>,
    title: &str,
) -> Result<Frame> {
    let goal =
        env.hole_world() + nalgebra::Vector3::new(env.given_goal().x, env.given_goal().y, 0.0);
    let marker = Marker {
        position: goal,
        radius: GOAL_MARKER_RADIUS,
        rgba: [0.1, 0.9, 0.2, 1.0],
    };
    let mut frame = renderer.frame(env.physics_mut(), &[marker])?;
    let mut lines = vec![(title.to_string(), WHITE), (state_line(row, env), WHITE)];
    if let Some(r) = row
        && let Some(o) = r.outcome
    {
        lines.push(outcome_line(o, r.step, env.task().reward.force_limit));
    }
    caption(&mut frame, &lines)?;
    Ok(frame)
}

/// Film `policy` from evaluation start `start` into `out`.
pub fn film_episode(
    env: &mut PegInHoleEnv,
    policy: &mut dyn Policy,
    start: usize,
    opts: &FilmOptions,
    out: &Output,
) -> Result<FilmSummary> {
    if !(1..=MAX_EVERY).contains(&opts.every) {
        return Err(Error::Invalid(format!(
            "--every {}: must be in 1..={MAX_EVERY}",
            opts.every
        )));
    }
    let began = Instant::now();
    let base = nalgebra::Vector3::from(env.profile().mount_pos);
    let view = View::of(opts.shot, env.hole_world(), base);
    let mut renderer = SceneRenderer::new(env.physics_mut(), opts.width, opts.height, view)?;
    let mut sink = Sink::open(out, opts.width, opts.height)?;
    let mut frames = 0;
    let delay = STEP_DELAY_CS * opts.every.clamp(1, MAX_EVERY) as u16;
    let rows = trace::run_traced(env, policy, start, |env, row| {
        if !wanted(opts, out, row) {
            return Ok(());
        }
        let frame = film_frame(&mut renderer, env, row, &opts.title)?;
        let last = row.is_some_and(|r| r.outcome.is_some());
        sink.push(frames, frame, if last { HOLD_LAST_CS } else { delay })?;
        frames += 1;
        Ok(())
    })?;
    sink.finish()?;
    Ok(FilmSummary {
        frames,
        steps: rows.len(),
        outcome: rows.last().and_then(|r| r.outcome),
        seconds: began.elapsed().as_secs_f64(),
    })
}
