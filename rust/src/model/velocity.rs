//! Per-dof velocity limits from the URDF's `<limit velocity="...">`.
use std::collections::HashMap;

/// rad/s (m/s for prismatic) for a dof whose joint declares no positive
/// finite velocity (no `<limit>`, `velocity="0"`, NaN, inf): slower than
/// any Shadow joint (2 rad/s), so a missing value never allows more speed.
pub const DEFAULT_VELOCITY: f64 = 1.0;

fn declared(j: &urdf_rs::Joint) -> Option<f64> {
    let v = j.limit.velocity;
    (v.is_finite() && v > 0.0).then_some(v)
}

/// One limit per dof (`dof_joints` order). A mimic joint moves at
/// `|multiplier|` times its dof's speed, so its own limit caps the dof too.
pub fn dof_velocities(
    dof_joints: &[&urdf_rs::Joint],
    all: &[urdf_rs::Joint],
    dof_of: &HashMap<&str, usize>,
) -> Vec<f64> {
    let mut v: Vec<f64> = dof_joints
        .iter()
        .map(|j| declared(j).unwrap_or(DEFAULT_VELOCITY))
        .collect();
    for j in all {
        let (Some(m), Some(vm)) = (&j.mimic, declared(j)) else {
            continue;
        };
        let k = m.multiplier.unwrap_or(1.0).abs();
        if let (Some(&d), true) = (dof_of.get(m.joint.as_str()), k.is_finite() && k > 0.0) {
            v[d] = v[d].min(vm / k);
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use crate::model::{HandModel, LoadOptions, DEFAULT_VELOCITY};

    fn load(joints: &str) -> HandModel {
        let xml = format!(
            "<robot name='t'><link name='a'/><link name='b'/><link name='c'/>{joints}</robot>"
        );
        HandModel::from_urdf_str(&xml, &LoadOptions::default()).unwrap()
    }

    #[test]
    fn shadow_hand_velocity_is_read_from_the_urdf() {
        let m = HandModel::shadow_hand();
        assert_eq!(m.velocity.len(), m.dof());
        assert!(m.velocity.iter().all(|&v| v == 2.0), "{:?}", m.velocity);
    }

    #[test]
    fn missing_or_invalid_velocity_gets_the_conservative_default() {
        let m = load(
            "<joint name='j1' type='continuous'><parent link='a'/><child link='b'/>\
             <axis xyz='1 0 0'/></joint>\
             <joint name='j2' type='revolute'><parent link='b'/><child link='c'/>\
             <axis xyz='1 0 0'/><limit lower='0' upper='1' effort='1' velocity='-3'/></joint>",
        );
        assert_eq!(m.velocity, vec![DEFAULT_VELOCITY; 2]);
    }

    #[test]
    fn a_mimic_joint_caps_its_dof() {
        let m = load(
            "<joint name='j1' type='revolute'><parent link='a'/><child link='b'/>\
             <axis xyz='1 0 0'/><limit lower='0' upper='1' effort='1' velocity='3'/></joint>\
             <joint name='j2' type='revolute'><parent link='b'/><child link='c'/>\
             <axis xyz='1 0 0'/><limit lower='0' upper='2' effort='1' velocity='2'/>\
             <mimic joint='j1' multiplier='-2'/></joint>",
        );
        assert_eq!(m.velocity, vec![1.0]);
    }
}
