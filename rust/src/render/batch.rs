//! Many configurations x many cameras in one call, parallel over images
//! with rayon. Output is `(N, V, H, W)` row-major, written in place.
use nalgebra::Point3;
use rayon::prelude::*;

use super::camera::{Camera, MAX_SIDE};
use super::raster::{render_with, Workspace};
use super::scene::{HandScene, Scene};
use crate::error::{Error, Result};
use crate::kinematics::Data;
use crate::limits::{check_coords, check_output, in_range, MAX_COORD};
use crate::model::HandModel;

/// Crop every image around a root-frame centre, one per configuration.
#[derive(Debug, Clone)]
pub struct CropSpec {
    pub centers: Vec<Point3<f64>>,
    pub cube: f64,
    pub size: usize,
}

impl CropSpec {
    /// Checks the crop before any camera or image exists.
    pub fn new(centers: Vec<Point3<f64>>, cube: f64, size: usize) -> Result<Self> {
        if size == 0 || size > MAX_SIDE {
            return Err(Error::Invalid(format!(
                "crop size must be between 1 and {MAX_SIDE} pixels, got {size}"
            )));
        }
        if !(cube > 0.0 && cube <= MAX_COORD) {
            return Err(Error::Invalid(format!(
                "crop cube must be positive and at most {MAX_COORD:e} m, got {cube}"
            )));
        }
        if let Some(i) = centers.iter().position(|c| !in_range(c.coords.as_slice())) {
            check_coords(&format!("crop centre {i}"), centers[i].coords.as_slice())?;
        }
        Ok(CropSpec {
            centers,
            cube,
            size,
        })
    }
}

/// Validates a render of `n` configurations (1 for a scene) from `cameras`
/// before any buffer exists: one resolution, and the images at
/// `bytes_per_pixel` within the output cap. Returns the image (width, height).
pub fn output_size(
    n: usize,
    cameras: &[Camera],
    crop: Option<&CropSpec>,
    bytes_per_pixel: usize,
) -> Result<(usize, usize)> {
    let (w, h) = resolution(cameras, crop)?;
    // Sides are at most MAX_SIDE: no overflow. Each image also has a camera.
    let image = w * h * bytes_per_pixel + std::mem::size_of::<Camera>();
    check_output("render", cameras.len(), image, "view")?;
    check_output(
        "render",
        n,
        cameras.len().saturating_mul(image),
        "configuration",
    )?;
    Ok((w, h))
}

/// The one (width, height) of every output image.
fn resolution(cameras: &[Camera], crop: Option<&CropSpec>) -> Result<(usize, usize)> {
    let Some(first) = cameras.first() else {
        return Err(Error::Invalid("no cameras given".into()));
    };
    if let Some(c) = crop {
        return Ok((c.size, c.size));
    }
    let (w, h) = (first.intrinsics.width, first.intrinsics.height);
    match cameras
        .iter()
        .position(|c| (c.intrinsics.width, c.intrinsics.height) != (w, h))
    {
        Some(v) => Err(Error::Invalid(format!(
            "camera {v} is {}x{} but camera 0 is {w}x{h}: one call renders one resolution",
            cameras[v].intrinsics.width, cameras[v].intrinsics.height
        ))),
        None => Ok((w, h)),
    }
}

/// The camera of each output image, `n * V + v`; all of one resolution.
pub fn image_cameras(n: usize, cameras: &[Camera], crop: Option<&CropSpec>) -> Result<Vec<Camera>> {
    if cameras.is_empty() {
        return Err(Error::Invalid("no cameras given".into()));
    }
    let out: Vec<Camera> = match crop {
        None => (0..n).flat_map(|_| cameras.iter().copied()).collect(),
        Some(c) => {
            if c.centers.len() != n {
                return Err(Error::Shape {
                    what: "crop centres".into(),
                    expected: format!("one per configuration ({n})"),
                    got: c.centers.len().to_string(),
                });
            }
            let mut out = Vec::with_capacity(n * cameras.len());
            for (i, centre) in c.centers.iter().enumerate() {
                for (v, cam) in cameras.iter().enumerate() {
                    let crop = cam.crop(centre, c.cube, c.size).map_err(|e| {
                        Error::Invalid(format!("crop of configuration {i}, camera {v}: {e}"))
                    })?;
                    out.push(crop);
                }
            }
            out
        }
    };
    resolution(cameras, crop)?;
    Ok(out)
}

fn check_out(what: &str, len: usize, images: usize, px: usize) -> Result<()> {
    if len == images * px {
        return Ok(());
    }
    Err(Error::Shape {
        what: what.into(),
        expected: format!("{images} images x {px} pixels"),
        got: len.to_string(),
    })
}

/// Renders the hand at each configuration of `qs` (`N * dof`, row-major) from
/// each camera (cropped if `crop` is given) into `depth` and `labels`.
pub fn render_hand(
    model: &HandModel,
    qs: &[f64],
    cameras: &[Camera],
    crop: Option<&CropSpec>,
    depth: &mut [f32],
    labels: Option<&mut [i32]>,
) -> Result<()> {
    let dof = model.dof();
    if qs.is_empty() || !qs.len().is_multiple_of(dof) {
        return Err(Error::Shape {
            what: "joint configurations".into(),
            expected: format!("N x {dof} values, N >= 1"),
            got: qs.len().to_string(),
        });
    }
    let n = qs.len() / dof;
    for (i, q) in qs.chunks(dof).enumerate() {
        model
            .check_q(q)
            .map_err(|e| Error::Invalid(format!("configuration {i}: {e}")))?;
    }
    let cams = image_cameras(n, cameras, crop)?;
    let px = cams[0].intrinsics.pixels();
    check_out("depth output", depth.len(), cams.len(), px)?;
    if let Some(l) = labels.as_deref() {
        check_out("label output", l.len(), cams.len(), px)?;
    }
    let views = cameras.len();
    let draw = |data: &mut Data, hand: &mut HandScene, i: usize, d: &mut [f32], l| {
        let q = &qs[(i / views) * dof..][..dof];
        model.forward(q, data);
        hand.update(data);
        WORKSPACE.with_borrow_mut(|ws| render_with(ws, &hand.scene, &cams[i], d, l))
    };
    if cams.len() == 1 {
        // One image: on this thread (a hop to rayon's pool costs more than a
        // small crop), with its scratch kept from the last call.
        let (mut data, mut hand) = (Data::new(model), HandScene::new(model));
        return draw(&mut data, &mut hand, 0, depth, labels);
    }
    let init = || (Data::new(model), HandScene::new(model));
    match labels {
        Some(l) => depth
            .par_chunks_mut(px)
            .zip(l.par_chunks_mut(px))
            .enumerate()
            .try_for_each_init(init, |(data, hand), (i, (d, l))| {
                draw(data, hand, i, d, Some(l))
            }),
        None => depth
            .par_chunks_mut(px)
            .enumerate()
            .try_for_each_init(init, |(data, hand), (i, d)| draw(data, hand, i, d, None)),
    }
}

thread_local! {
    /// Each thread's render scratch, kept between calls: a mesh hand's is
    /// a few hundred kB, which a one-crop call would otherwise allocate and
    /// fault in afresh.
    static WORKSPACE: std::cell::RefCell<Workspace> = Default::default();
}

/// Renders one scene from each camera (all of one resolution).
pub fn render_scene(
    scene: &Scene,
    cameras: &[Camera],
    depth: &mut [f32],
    labels: Option<&mut [i32]>,
) -> Result<()> {
    let cams = image_cameras(1, cameras, None)?;
    let px = cams[0].intrinsics.pixels();
    check_out("depth output", depth.len(), cams.len(), px)?;
    match labels {
        Some(l) => {
            check_out("label output", l.len(), cams.len(), px)?;
            depth
                .par_chunks_mut(px)
                .zip(l.par_chunks_mut(px))
                .zip(&cams)
                .try_for_each_init(Workspace::default, |ws, ((d, l), c)| {
                    render_with(ws, scene, c, d, Some(l))
                })
        }
        None => depth
            .par_chunks_mut(px)
            .zip(&cams)
            .try_for_each_init(Workspace::default, |ws, (d, c)| {
                render_with(ws, scene, c, d, None)
            }),
    }
}
