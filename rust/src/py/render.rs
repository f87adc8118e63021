//! Rendering bindings: the `Camera` class, `HandModel.render_depth` and the
//! low-level `render_shapes` for arbitrary posed primitives.
use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Translation3, Vector3};
use numpy::PyArrayDyn;
use parry3d::math::Vec3;
use parry3d::shape::SharedShape;
use pyo3::prelude::*;
use pyo3::types::{PyAny, PySequence};

use super::convert::{detached, err, f64_array, filled, to_numpy, unravel, value_err, Real};
use super::hand::HandModel;
use crate::render::camera::rotation_from_matrix;
use crate::render::{self as r, output_size, CropSpec, Intrinsics, Scene};

/// A pinhole depth camera, OpenCV axes (x right, y down, z forward).
#[pyclass(module = "shadowmap._core", frozen, from_py_object)]
#[derive(Clone)]
pub struct Camera {
    pub cam: r::Camera,
}

/// A 4x4 rigid transform from any array-like, checked.
fn isometry(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Isometry3<f64>> {
    let a = f64_array(obj, name)?;
    if a.shape != [4, 4] {
        return Err(value_err(format!(
            "{name}: expected a 4x4 matrix, got shape {:?}",
            a.shape
        )));
    }
    let m = Matrix4::from_row_slice(a.slice()?);
    let last = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
    if last != [0.0, 0.0, 0.0, 1.0] {
        return Err(value_err(format!(
            "{name}: last row must be [0, 0, 0, 1], got {last:?}"
        )));
    }
    let rot = rotation_from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned(), name).map_err(err)?;
    let t = Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    Ok(Isometry3::from_parts(t, rot))
}

fn vec3(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; 3]> {
    let a = f64_array(obj, name)?;
    match a.slice()? {
        [x, y, z] if a.shape.len() == 1 => Ok([*x, *y, *z]),
        _ => Err(value_err(format!(
            "{name}: expected 3 values, got shape {:?}",
            a.shape
        ))),
    }
}

fn intrinsics(k: [Real; 4], width: i64, height: i64) -> PyResult<Intrinsics> {
    let [fx, fy, cx, cy] = k.map(|v| v.0);
    let side = |v: i64, what: &str| {
        usize::try_from(v)
            .map_err(|_| value_err(format!("camera {what} must be positive, got {v}")))
    };
    Intrinsics::new(
        fx,
        fy,
        cx,
        cy,
        side(width, "width")?,
        side(height, "height")?,
    )
    .map_err(err)
}

#[pymethods]
impl Camera {
    /// `pose`: 4x4 camera-to-root transform (OpenCV axes); identity if None.
    #[new]
    #[pyo3(signature = (fx, fy, cx, cy, width, height, pose=None, near=Real(0.05), far=Real(3.0)))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        fx: Real,
        fy: Real,
        cx: Real,
        cy: Real,
        width: i64,
        height: i64,
        pose: Option<&Bound<'_, PyAny>>,
        near: Real,
        far: Real,
    ) -> PyResult<Self> {
        let k = intrinsics([fx, fy, cx, cy], width, height)?;
        let pose = match pose {
            Some(p) => isometry(p, "pose")?,
            None => Isometry3::identity(),
        };
        Ok(Camera {
            cam: r::Camera::new(k, pose, near.0, far.0).map_err(err)?,
        })
    }

    /// From a Gazebo-style pose: position `xyz`, fixed-axis `rpy`, looking along its +x.
    /// Intrinsics and clip distances left out are TeachNet's (`Intrinsics::teachnet`).
    #[classmethod]
    #[pyo3(signature = (xyz, rpy, fx=None, fy=None, cx=None, cy=None, width=None, height=None, near=None, far=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_gazebo(
        _cls: &Bound<'_, pyo3::types::PyType>,
        xyz: &Bound<'_, PyAny>,
        rpy: &Bound<'_, PyAny>,
        fx: Option<Real>,
        fy: Option<Real>,
        cx: Option<Real>,
        cy: Option<Real>,
        width: Option<i64>,
        height: Option<i64>,
        near: Option<Real>,
        far: Option<Real>,
    ) -> PyResult<Self> {
        let t = r::Intrinsics::teachnet();
        let (tn, tf) = r::Intrinsics::TEACHNET_CLIP;
        let or = |v: Option<Real>, d: f64| v.unwrap_or(Real(d));
        let k = intrinsics(
            [or(fx, t.fx), or(fy, t.fy), or(cx, t.cx), or(cy, t.cy)],
            width.unwrap_or(t.width as i64),
            height.unwrap_or(t.height as i64),
        )?;
        let (xyz, rpy) = (vec3(xyz, "xyz")?, vec3(rpy, "rpy")?);
        let cam = r::Camera::from_gazebo(xyz, rpy, k, or(near, tn).0, or(far, tf).0);
        Ok(Camera {
            cam: cam.map_err(err)?,
        })
    }

    /// From OpenCV extrinsics, `x_cam = R @ x_root + t`.
    #[classmethod]
    #[pyo3(signature = (r, t, fx, fy, cx, cy, width, height, near=Real(0.05), far=Real(3.0)))]
    #[allow(clippy::too_many_arguments)]
    fn from_opencv(
        _cls: &Bound<'_, pyo3::types::PyType>,
        r: &Bound<'_, PyAny>,
        t: &Bound<'_, PyAny>,
        fx: Real,
        fy: Real,
        cx: Real,
        cy: Real,
        width: i64,
        height: i64,
        near: Real,
        far: Real,
    ) -> PyResult<Self> {
        let k = intrinsics([fx, fy, cx, cy], width, height)?;
        let ra = f64_array(r, "R")?;
        if ra.shape != [3, 3] {
            return Err(value_err(format!(
                "R: expected a 3x3 matrix, got shape {:?}",
                ra.shape
            )));
        }
        let rm = Matrix3::from_row_slice(ra.slice()?);
        let tv = Vector3::from(vec3(t, "t")?);
        Ok(Camera {
            cam: r::Camera::from_opencv(&rm, &tv, k, near.0, far.0).map_err(err)?,
        })
    }

    /// The virtual camera of a DeepPrior++ crop: `size` x `size` pixels covering
    /// the metric `cube` (m) around root-frame point `center`.
    #[pyo3(signature = (center, cube=None, size=None))]
    fn crop(
        &self,
        center: &Bound<'_, PyAny>,
        cube: Option<Real>,
        size: Option<i64>,
    ) -> PyResult<Self> {
        let c = Point3::from(vec3(center, "center")?);
        let (cube, size) = crop_or_spec(cube, size);
        let spec = CropSpec::new(vec![c], cube, crop_size(size)?).map_err(err)?;
        Ok(Camera {
            cam: self.cam.crop(&c, spec.cube, spec.size).map_err(err)?,
        })
    }

    /// Root-frame points (..., 3) to (..., 3) = (u, v, z). A point at or
    /// behind the camera plane (z <= 0) has no image: an error naming it.
    fn project<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let a = f64_array(points, "points")?;
        let Some((3, lead)) = a.shape.split_last() else {
            return Err(value_err(format!(
                "points: expected shape (..., 3), got {:?}",
                a.shape
            )));
        };
        let mut out = Vec::with_capacity(a.slice()?.len());
        for (i, p) in a.slice()?.chunks(3).enumerate() {
            let p = Point3::new(p[0], p[1], p[2]);
            let (u, v, z) = self.cam.project(&p).ok_or_else(|| {
                value_err(format!(
                    "points{:?} is at or behind the camera plane (camera z = {:?} m): \
                     it has no image",
                    unravel(i, lead),
                    self.cam.to_camera(&p).z
                ))
            })?;
            out.extend([u, v, z]);
        }
        to_numpy(py, out, &a.shape)
    }

    /// Pixel coordinates and z-depth (..., 3) back to root-frame points (..., 3).
    fn back_project<'py>(
        &self,
        py: Python<'py>,
        uvz: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let a = f64_array(uvz, "uvz")?;
        if a.shape.last() != Some(&3) {
            return Err(value_err(format!(
                "uvz: expected shape (..., 3), got {:?}",
                a.shape
            )));
        }
        let out: Vec<f64> = a
            .slice()?
            .chunks(3)
            .flat_map(|p| {
                self.cam
                    .back_project(p[0], p[1], p[2])
                    .coords
                    .as_slice()
                    .to_vec()
            })
            .collect();
        to_numpy(py, out, &a.shape)
    }

    #[getter]
    fn fx(&self) -> f64 {
        self.cam.intrinsics.fx
    }
    #[getter]
    fn fy(&self) -> f64 {
        self.cam.intrinsics.fy
    }
    #[getter]
    fn cx(&self) -> f64 {
        self.cam.intrinsics.cx
    }
    #[getter]
    fn cy(&self) -> f64 {
        self.cam.intrinsics.cy
    }
    #[getter]
    fn width(&self) -> usize {
        self.cam.intrinsics.width
    }
    #[getter]
    fn height(&self) -> usize {
        self.cam.intrinsics.height
    }
    #[getter]
    fn near(&self) -> f64 {
        self.cam.near
    }
    #[getter]
    fn far(&self) -> f64 {
        self.cam.far
    }

    /// 4x4 camera-to-root transform (OpenCV axes).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let m = self.cam.pose.to_homogeneous();
        to_numpy(py, m.transpose().as_slice().to_vec(), &[4, 4])
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let py = slf.py();
        let c = &slf.get().cam;
        let k = &c.intrinsics;
        let pose = slf.get().pose(py)?;
        let args = (
            k.fx, k.fy, k.cx, k.cy, k.width, k.height, pose, c.near, c.far,
        );
        Ok((
            py.get_type::<Camera>().into_any(),
            args.into_pyobject(py)?.into_any(),
        ))
    }

    fn __repr__(&self) -> String {
        let k = &self.cam.intrinsics;
        let t = self.cam.pose.translation.vector;
        format!(
            "Camera({}x{}, fx={:.3}, fy={:.3}, cx={:.3}, cy={:.3}, at=({:.3}, {:.3}, {:.3}), near={}, far={})",
            k.width, k.height, k.fx, k.fy, k.cx, k.cy, t.x, t.y, t.z, self.cam.near, self.cam.far
        )
    }
}

fn crop_size(size: i64) -> PyResult<usize> {
    usize::try_from(size)
        .ok()
        .filter(|&s| s > 0)
        .ok_or_else(|| value_err(format!("crop size must be positive, got {size}")))
}

/// A Camera or a sequence of Cameras: (cameras, whether a V axis is returned).
fn cameras_of(obj: &Bound<'_, PyAny>) -> PyResult<(Vec<r::Camera>, bool)> {
    if let Ok(c) = obj.cast::<Camera>() {
        return Ok((vec![c.get().cam], false));
    }
    let seq = obj
        .cast::<PySequence>()
        .map_err(|_| value_err("cameras: expected a Camera or a sequence of Cameras"))?;
    // A camera is ~20 times its list entry: bounded like an output.
    let len = seq.len()?;
    let camera = std::mem::size_of::<r::Camera>();
    crate::limits::check_output("cameras", len, camera, "camera").map_err(err)?;
    let mut out = Vec::with_capacity(len);
    for (i, item) in seq.try_iter()?.enumerate() {
        let item = item?;
        let c = item
            .cast::<Camera>()
            .map_err(|_| value_err(format!("cameras[{i}] is not a Camera")))?;
        out.push(c.get().cam);
    }
    if out.is_empty() {
        return Err(value_err("cameras: the sequence is empty"));
    }
    Ok((out, true))
}

type Rendered<'py> = (Bound<'py, PyAny>, Option<Bound<'py, PyAny>>);

/// Wraps depth (metres, or millimetres as uint16) and labels as NumPy arrays.
fn outputs<'py>(
    py: Python<'py>,
    depth: Vec<f32>,
    labels: Option<Vec<i32>>,
    shape: &[usize],
    units: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let d = match units {
        "m" => to_numpy(py, depth, shape)?.into_any(),
        // Rounded, saturating at 65.535 m; 0 stays "no data".
        _ => to_numpy(
            py,
            depth
                .iter()
                .map(|&z| (z * 1000.0).round().min(65535.0) as u16)
                .collect(),
            shape,
        )?
        .into_any(),
    };
    let pair: Rendered = (
        d,
        labels
            .map(|l| to_numpy(py, l, shape).map(|a| a.into_any()))
            .transpose()?,
    );
    match pair {
        (d, None) => Ok(d),
        (d, Some(l)) => Ok((d, l).into_pyobject(py)?.into_any()),
    }
}

/// Output bytes per pixel: f32 depth, i32 labels, u16 millimetres.
fn pixel_bytes(labels: bool, units: &str) -> usize {
    4 + if labels { 4 } else { 0 } + if units == "mm" { 2 } else { 0 }
}

fn check_units(units: &str) -> PyResult<()> {
    match units {
        "m" | "mm" => Ok(()),
        _ => Err(value_err(format!(
            "units: expected 'm' (float32) or 'mm' (uint16), got {units:?}"
        ))),
    }
}

#[pymethods]
impl HandModel {
    /// Depth images of the hand at `q` ((dof,) or (N, dof)) from `cameras`
    /// (a Camera or a sequence): (H, W), (V, H, W), (N, H, W) or (N, V, H, W)
    /// as the inputs have those axes. `crop`: root-frame centre(s), (3,) or
    /// (N, 3), of a `cube` (m) rendered at `size` x `size` by each camera's
    /// crop camera. `units`: "m" float32 or "mm" uint16, 0 = no hit.
    /// `return_labels`: also the int32 link index per pixel (-1 = none).
    #[pyo3(signature = (q, cameras, *, crop=None, cube=None, size=None, return_labels=false, units="m"))]
    #[allow(clippy::too_many_arguments)]
    fn render_depth<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        cameras: &Bound<'py, PyAny>,
        crop: Option<&Bound<'py, PyAny>>,
        cube: Option<Real>,
        size: Option<i64>,
        return_labels: bool,
        units: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        check_units(units)?;
        let (cube, size) = crop_or_spec(cube, size);
        let (lead, arr) = self.configs(q)?;
        let qs = arr.slice()?;
        let n = lead.iter().product::<usize>();
        let (cams, has_v) = cameras_of(cameras)?;
        let spec = match crop {
            None => None,
            Some(c) => {
                let a = f64_array(c, "crop")?;
                let flat = a.slice()?;
                let centres: Vec<Point3<f64>> = match a.shape.as_slice() {
                    [3] => vec![Point3::new(flat[0], flat[1], flat[2]); n],
                    [m, 3] if *m == n && !lead.is_empty() => flat.chunks(3).map(|p| Point3::new(p[0], p[1], p[2])).collect(),
                    s => return Err(value_err(format!("crop: expected centre(s) of shape (3,) or (N, 3) with N = {n} configurations, got {s:?}"))),
                };
                Some(CropSpec::new(centres, cube, crop_size(size)?).map_err(err)?)
            }
        };
        let bpp = pixel_bytes(return_labels, units);
        let (w, h) = output_size(n, &cams, spec.as_ref(), bpp).map_err(err)?;
        let total = n * cams.len() * w * h;
        let mut depth = filled(total, 0.0f32)?;
        let mut labels = return_labels.then(|| filled(total, -1i32)).transpose()?;
        let model = &self.model;
        let (depth, labels) = detached(py, || -> crate::Result<_> {
            r::render_hand(
                model,
                qs,
                &cams,
                spec.as_ref(),
                &mut depth,
                labels.as_deref_mut(),
            )?;
            Ok((depth, labels))
        })?
        .map_err(err)?;
        let mut shape = lead;
        if has_v {
            shape.push(cams.len());
        }
        shape.extend([h, w]);
        outputs(py, depth, labels, &shape, units)
    }
}

/// One primitive from `(kind, size, pose, label)`: "sphere" [r], "box"
/// [hx, hy, hz] half extents, "capsule"/"cylinder" [r, half_length] along
/// z, "convex" (M, 3) points.
fn shape_of(item: &Bound<'_, PyAny>, i: usize) -> PyResult<(SharedShape, Isometry3<f64>, i32)> {
    let (kind, size, pose, label): (String, Bound<'_, PyAny>, Bound<'_, PyAny>, i32) =
        item.extract().map_err(|_| {
            value_err(format!(
                "shapes[{i}]: expected (kind, size, pose 4x4, label)"
            ))
        })?;
    let a = f64_array(&size, &format!("shapes[{i}] size"))?;
    let v = a.slice()?;
    let pose = isometry(&pose, &format!("shapes[{i}] pose"))?;
    let bad = |want: &str| {
        value_err(format!(
            "shapes[{i}] {kind}: expected {want}, got shape {:?}",
            a.shape
        ))
    };
    crate::limits::check_coords(&format!("shapes[{i}] {kind} size"), v).map_err(err)?;
    if kind != "convex" && v.iter().any(|&x| x <= 0.0) {
        return Err(value_err(format!(
            "shapes[{i}] {kind}: sizes must be positive, got {v:?}"
        )));
    }
    let f = |k: usize| v[k] as f32;
    let z_to_y =
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let shape = match (kind.as_str(), v.len()) {
        ("sphere", 1) => (SharedShape::ball(f(0)), pose),
        ("box", 3) => (SharedShape::cuboid(f(0), f(1), f(2)), pose),
        ("capsule", 2) => (SharedShape::capsule_z(f(1), f(0)), pose),
        // parry's cylinder runs along y.
        ("cylinder", 2) => (SharedShape::cylinder(f(1), f(0)), pose * z_to_y),
        ("convex", n) if n >= 12 && a.shape.len() == 2 && a.shape[1] == 3 => {
            let pts: Vec<Vec3> = v
                .chunks(3)
                .map(|p| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32))
                .collect();
            let hull = SharedShape::convex_hull(&pts).ok_or_else(|| {
                value_err(format!("shapes[{i}] convex: the points span no volume"))
            })?;
            (hull, pose)
        }
        ("sphere", _) => return Err(bad("[radius]")),
        ("box", _) => return Err(bad("[hx, hy, hz]")),
        ("capsule" | "cylinder", _) => return Err(bad("[radius, half_length]")),
        ("convex", _) => return Err(bad("(M, 3) points, M >= 4")),
        _ => {
            return Err(value_err(format!(
                "shapes[{i}]: unknown kind {kind:?} (sphere, box, capsule, cylinder, convex)"
            )))
        }
    };
    if label < 0 {
        return Err(value_err(format!(
            "shapes[{i}]: label must be >= 0, got {label}"
        )));
    }
    Ok((shape.0, shape.1, label))
}

/// Renders arbitrary posed primitives (see `shape_of`) from `cameras`.
#[pyfunction]
#[pyo3(signature = (shapes, cameras, *, return_labels=false, units="m"))]
pub fn render_shapes<'py>(
    py: Python<'py>,
    shapes: &Bound<'py, PyAny>,
    cameras: &Bound<'py, PyAny>,
    return_labels: bool,
    units: &str,
) -> PyResult<Bound<'py, PyAny>> {
    check_units(units)?;
    let (cams, has_v) = cameras_of(cameras)?;
    let seq = shapes
        .cast::<PySequence>()
        .map_err(|_| value_err("shapes: expected a sequence of (kind, size, pose, label)"))?;
    let mut scene = Scene::new();
    for (i, item) in seq.try_iter()?.enumerate() {
        let (s, pose, label) = shape_of(&item?, i)?;
        scene.push(s, pose, label).map_err(err)?;
    }
    let bpp = pixel_bytes(return_labels, units);
    let (w, h) = output_size(1, &cams, None, bpp).map_err(err)?;
    let total = cams.len() * w * h;
    let mut depth = filled(total, 0.0f32)?;
    let mut labels = return_labels.then(|| filled(total, -1i32)).transpose()?;
    let (depth, labels) = detached(py, || -> crate::Result<_> {
        r::render_scene(&scene, &cams, &mut depth, labels.as_deref_mut())?;
        Ok((depth, labels))
    })?
    .map_err(err)?;
    let mut shape = if has_v { vec![cams.len()] } else { vec![] };
    shape.extend([h, w]);
    outputs(py, depth, labels, &shape, units)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Camera>()?;
    m.add_function(pyo3::wrap_pyfunction!(render_shapes, m)?)?;
    m.add("TEACHNET_VIEWS_JSON", r::TEACHNET_VIEWS_JSON)?;
    Ok(())
}

/// A crop's cube (m) and size, the spec's crop where not given.
fn crop_or_spec(cube: Option<Real>, size: Option<i64>) -> (f64, i64) {
    (
        cube.map_or(crate::spec::CROP_CUBE_MM / 1000.0, |c| c.0),
        size.unwrap_or(crate::spec::CROP_SIZE as i64),
    )
}
