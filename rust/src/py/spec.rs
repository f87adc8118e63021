//! `_core.SPEC`: the one export of `crate::spec` (joint orders, fingers,
//! keypoints, BigHand skeleton, wrist, distal coupling, the crop) as a dict.
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::spec as s;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let d = PyDict::new(py);
    d.set_item("shadow_joints", s::SHADOW_JOINTS.to_vec())?;
    d.set_item("teachnet_joints", s::TEACHNET_JOINTS.to_vec())?;
    d.set_item("fingers", s::FINGERS.to_vec())?;
    d.set_item("keypoint_kinds", s::KEYPOINT_KINDS.to_vec())?;
    d.set_item("keypoints", s::shadow_keypoints())?;
    d.set_item("wrist_joints", s::WRIST_JOINTS.to_vec())?;
    d.set_item("distal_joints", s::DISTAL_JOINTS.to_vec())?;
    d.set_item("coupled_pairs", s::COUPLED.to_vec())?;
    let held = PyDict::new(py);
    for (mode, roles) in s::DISTAL_MODES {
        let joints = PyDict::new(py);
        for ((j1, _), role) in s::DISTAL_JOINTS.iter().zip(roles) {
            if let Some(name) = role.held_name() {
                joints.set_item(*j1, name)?;
            }
        }
        held.set_item(mode, joints)?;
    }
    d.set_item("held_joints", held)?;
    d.set_item("bighand_joints", s::BIGHAND_NAMES.to_vec())?;
    d.set_item("bighand_fingers", s::BIGHAND_FINGERS.to_vec())?;
    d.set_item(
        "bighand_of_finger",
        s::BIGHAND_OF_FINGER.map(|f| f.to_vec()).to_vec(),
    )?;
    d.set_item("bighand_palm", s::BIGHAND_PALM.to_vec())?;
    let crop = PyDict::new(py);
    crop.set_item("size", s::CROP_SIZE)?;
    crop.set_item("cube_mm", s::CROP_CUBE_MM)?;
    d.set_item("crop", crop)?;
    m.add("SPEC", d)
}
