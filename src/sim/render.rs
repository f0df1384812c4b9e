//! Offscreen pictures of the task scene, drawn by MuJoCo's own renderer (mujoco-rs
//! `MjRenderer`: an OpenGL context on a headless EGL device, which Mesa's software rasterizer
//! provides on a machine without a GPU).
//!
//! With `physics.rs`, whose model and data it draws, the only file that talks to mujoco-rs.
//! It knows cameras, markers and pixels, nothing of episodes or files: `study::media` runs the
//! episode, writes the caption and encodes the frames.

use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use nalgebra::Vector3;

use crate::error::{Error, Result};
use crate::sim::physics::Physics;
use crate::sim::scene::CUTAWAY_GROUP;

/// Debian packages that give EGL with Mesa's software rasterizer.
pub const EGL_PACKAGES: &str = "libegl1 libegl-mesa0 libgl1-mesa-dri";
/// Largest frame (pixels): the offscreen buffer `scene.rs` asks MuJoCo for.
pub const MAX_WIDTH: usize = 1280;
pub const MAX_HEIGHT: usize = 960;
/// Visual-only geoms a frame may add (markers).
const MAX_MARKERS: usize = 16;

/// Where the camera stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shot {
    /// The peg and the hole, from the side and a little above, with the near half of the
    /// hole block cut away.
    Close,
    /// The whole arm and the hole.
    Wide,
}

/// A free camera as MuJoCo's `mjvCamera` holds it: it looks at `lookat` (world, m) from
/// `distance` (m), turned by `azimuth` about world z and tilted by `elevation` (degrees;
/// negative looks down). `cutaway` hides the near half of the hole block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub lookat: Vector3<f64>,
    pub distance: f64,
    pub azimuth: f64,
    pub elevation: f64,
    pub cutaway: bool,
}

impl View {
    /// A view of `shot` for a scene whose hole top centre is `hole` and whose arm stands on
    /// `base` (world, m).
    pub fn of(shot: Shot, hole: Vector3<f64>, base: Vector3<f64>) -> Self {
        match shot {
            // From −y (the side `scene::CUTAWAY_GROUP` opens), across the arm's reach, so the
            // arm never hides the peg; 3 cm above the face centres the start heights (2–5 cm)
            // and the 3 cm deep hole in one frame.
            Shot::Close => Self {
                lookat: hole + Vector3::new(0.0, 0.0, 0.03),
                distance: 0.34,
                azimuth: 90.0,
                elevation: -12.0,
                cutaway: true,
            },
            Shot::Wide => Self {
                lookat: 0.5 * (hole + base) + Vector3::new(0.0, 0.0, 0.25),
                distance: 1.2,
                azimuth: 120.0,
                elevation: -15.0,
                cutaway: false,
            },
        }
    }

    fn camera(&self) -> MjvCamera {
        MjvCamera {
            type_: MjtCamera::mjCAMERA_FREE as i32,
            lookat: self.lookat.into(),
            distance: self.distance,
            azimuth: self.azimuth,
            elevation: self.elevation,
            ..MjvCamera::default()
        }
    }
}

/// A visual-only sphere drawn into a frame (it is no part of the physics model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    /// Centre (world, m).
    pub position: Vector3<f64>,
    pub radius: f64,
    pub rgba: [f32; 4],
}

/// One picture: `width × height` pixels, RGB, rows from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// An offscreen renderer for one arm's scene.
pub struct SceneRenderer {
    renderer: MjRenderer,
    camera: MjvCamera,
    width: usize,
    height: usize,
    /// Vertical field of view (degrees).
    fovy: f64,
}

fn render_error(e: RendererError) -> Error {
    let detail = std::error::Error::source(&e).map_or(String::new(), |s| format!(": {s}"));
    Error::Render(format!("{e}{detail}"))
}

impl SceneRenderer {
    /// Open an offscreen context of `width × height` pixels on the scene of `physics`.
    pub fn new(physics: &mut Physics, width: usize, height: usize, view: View) -> Result<Self> {
        if !(16..=MAX_WIDTH).contains(&width) || !(16..=MAX_HEIGHT).contains(&height) {
            return Err(Error::Invalid(format!(
                "frame size {width}x{height}: width must be in 16..={MAX_WIDTH} and height in 16..={MAX_HEIGHT}"
            )));
        }
        let camera = view.camera();
        let mut opts = MjvOption::default();
        opts.geomgroup[CUTAWAY_GROUP] = u8::from(!view.cutaway);
        // The sites (flange, F/T, tip) are markers for the code, clutter in a picture.
        opts.sitegroup = [0; 6];
        let model = physics.mj_data_mut().model();
        let fovy = f64::from(model.vis().global.fovy);
        let renderer = MjRenderer::builder()
            .width(width as u32)
            .height(height as u32)
            .num_visual_user_geom(MAX_MARKERS as u32)
            .camera(camera.clone())
            .opts(opts)
            .build(model)
            .map_err(|e| match e {
                RendererError::GlutinError(g) => Error::Render(format!(
                    "cannot open an offscreen EGL display ({g}); install EGL with Mesa's software rasterizer (Debian: apt-get install {EGL_PACKAGES})"
                )),
                other => render_error(other),
            })?;
        Ok(Self {
            renderer,
            camera,
            width,
            height,
            fovy,
        })
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Draw the current state of `physics` with `markers`.
    pub fn frame(&mut self, physics: &mut Physics, markers: &[Marker]) -> Result<Frame> {
        if markers.len() > MAX_MARKERS {
            return Err(Error::Invalid(format!(
                "{} markers in one frame (at most {MAX_MARKERS})",
                markers.len()
            )));
        }
        let scene = self.renderer.user_scene_mut();
        scene.clear_geom();
        for m in markers {
            // SAFETY: the geom keeps matid, texid and objid at -1 (none), as create_geom sets
            // them; nothing here indexes the context's arrays.
            unsafe {
                scene.create_geom(
                    MjtGeom::mjGEOM_SPHERE,
                    Some([m.radius; 3]),
                    Some(m.position.into()),
                    None,
                    Some(m.rgba),
                );
            }
        }
        self.renderer
            .sync_data(physics.mj_data_mut())
            .map_err(render_error)?;
        self.renderer.render().map_err(render_error)?;
        let rgb = self
            .renderer
            .rgb_flat()
            .ok_or_else(|| Error::Render("RGB rendering is off".into()))?
            .to_vec();
        Ok(Frame {
            width: self.width,
            height: self.height,
            rgb,
        })
    }

    /// Where the world point `p` lands in a frame (pixels from the top left; `None` behind
    /// the camera). The pinhole of MuJoCo's free camera: its frame from `mjv_cameraFrame`,
    /// the vertical field of view `fovy`, the horizontal one from the frame's aspect.
    pub fn project(&self, physics: &mut Physics, p: &Vector3<f64>) -> Option<(f64, f64)> {
        let (pos, forward, up, right) = self.camera.frame(physics.mj_data_mut());
        let d = p - Vector3::from(pos);
        let z = d.dot(&Vector3::from(forward));
        if z <= 0.0 {
            return None;
        }
        let half = (0.5 * self.fovy).to_radians().tan();
        let aspect = self.width as f64 / self.height as f64;
        let x = d.dot(&Vector3::from(right)) / (z * half * aspect);
        let y = d.dot(&Vector3::from(up)) / (z * half);
        Some((
            0.5 * (x + 1.0) * self.width as f64,
            0.5 * (1.0 - y) * self.height as f64,
        ))
    }
}
