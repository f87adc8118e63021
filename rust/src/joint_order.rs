//! The project's one source of truth for Shadow joint order and finger naming.

/// Canonical order of the 24 Shadow joints, used everywhere in shadowmap.
pub const SHADOW_JOINTS: [&str; 24] = [
    "WRJ2", "WRJ1", "FFJ4", "FFJ3", "FFJ2", "FFJ1", "MFJ4", "MFJ3", "MFJ2", "MFJ1", "RFJ4", "RFJ3",
    "RFJ2", "RFJ1", "LFJ5", "LFJ4", "LFJ3", "LFJ2", "LFJ1", "THJ5", "THJ4", "THJ3", "THJ2", "THJ1",
];

/// The released TeachNet network's 22 outputs: FF, LF, MF, RF, TH (no wrist).
pub const TEACHNET_JOINTS: [&str; 22] = [
    "FFJ4", "FFJ3", "FFJ2", "FFJ1", "LFJ5", "LFJ4", "LFJ3", "LFJ2", "LFJ1", "MFJ4", "MFJ3", "MFJ2",
    "MFJ1", "RFJ4", "RFJ3", "RFJ2", "RFJ1", "THJ5", "THJ4", "THJ3", "THJ2", "THJ1",
];

/// Finger link prefixes, thumb last.
pub const FINGERS: [&str; 5] = ["ff", "mf", "rf", "lf", "th"];

/// Keypoint kinds per finger and the Shadow link whose origin marks them.
pub const KEYPOINT_KINDS: [(&str, &str); 4] = [
    ("mcp", "proximal"),
    ("pip", "middle"),
    ("dip", "distal"),
    ("tip", "tip"),
];

/// Keypoint names (`ff_mcp`, ...) and the link each one is the origin of.
pub fn shadow_keypoints() -> Vec<(String, String)> {
    let mut out = Vec::with_capacity(20);
    for f in FINGERS {
        for (kind, link) in KEYPOINT_KINDS {
            out.push((format!("{f}_{kind}"), format!("{f}{link}")));
        }
    }
    out
}

/// Index in the canonical order of each TeachNet output.
pub fn teachnet_to_canonical_index() -> [usize; 22] {
    let mut idx = [0usize; 22];
    for (i, name) in TEACHNET_JOINTS.iter().enumerate() {
        idx[i] = SHADOW_JOINTS.iter().position(|n| n == name).unwrap_or(0);
    }
    idx
}

/// The common prefix (`rh_`, `""`) if `names` holds all 24 Shadow joints under it.
pub fn detect_shadow_prefix<'a>(names: impl Iterator<Item = &'a str> + Clone) -> Option<String> {
    let first = names
        .clone()
        .find_map(|n| n.strip_suffix("WRJ2").map(str::to_string))?;
    let all = SHADOW_JOINTS
        .iter()
        .all(|j| names.clone().any(|n| n == format!("{first}{j}")));
    all.then_some(first)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn teachnet_mapping_is_a_subset_of_canonical() {
        let idx = teachnet_to_canonical_index();
        for (i, &c) in idx.iter().enumerate() {
            assert_eq!(SHADOW_JOINTS[c], TEACHNET_JOINTS[i]);
        }
    }

    #[test]
    fn prefix_detection() {
        let names: Vec<String> = SHADOW_JOINTS.iter().map(|j| format!("rh_{j}")).collect();
        let p = detect_shadow_prefix(names.iter().map(String::as_str));
        assert_eq!(p.as_deref(), Some("rh_"));
        let partial = ["WRJ2", "WRJ1"];
        assert_eq!(detect_shadow_prefix(partial.iter().copied()), None);
    }
}
