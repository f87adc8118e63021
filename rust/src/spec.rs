//! The one home of every Shadow hand and BigHand fact: joint orders, fingers,
//! keypoints, the BigHand skeleton, the wrist and the distal coupling. The
//! binding exports it once (`_core.SPEC`); `shadowmap.spec` reads that.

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

/// The wrist joints, always held by the retargeter (at its `wrist` option).
pub const WRIST_JOINTS: [&str; 2] = ["WRJ2", "WRJ1"];

/// Each finger's distal joint (J1) and its J2, in `FINGERS` order.
pub const DISTAL_JOINTS: [(&str, &str); 5] = [
    ("FFJ1", "FFJ2"),
    ("MFJ1", "MFJ2"),
    ("RFJ1", "RFJ2"),
    ("LFJ1", "LFJ2"),
    ("THJ1", "THJ2"),
];

/// (J1, J2) of the real hand's tendon-coupled fingers: one tendon drives
/// both, J1 <= J2. FF, MF, RF, LF; the thumb's joints are independent.
pub const COUPLED: [(&str, &str); 4] = [
    ("FFJ1", "FFJ2"),
    ("MFJ1", "MFJ2"),
    ("RFJ1", "RFJ2"),
    ("LFJ1", "LFJ2"),
];

/// What a retargeting distal mode does with a finger's J1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DistalRole {
    /// Solved like any other joint.
    Solved,
    /// Held at the `distal_angle` option.
    Held,
    /// `J1 = coupling_ratio * J2`, not a variable of its own.
    FollowsJ2,
}

impl DistalRole {
    /// Its name in `_core.SPEC["held_joints"]`: the option holding the
    /// joint's value, or "follows_j2"; None for a solved joint.
    pub fn held_name(self) -> Option<&'static str> {
        match self {
            DistalRole::Solved => None,
            DistalRole::Held => Some("distal_angle"),
            DistalRole::FollowsJ2 => Some("follows_j2"),
        }
    }
}

/// The distal modes by option name, in `retarget::Distal`'s order, with the
/// role of each finger's J1 (`DISTAL_JOINTS` order). "coupled" holds THJ1:
/// from the short distal segment its label is the least stable of all
/// (docs/mapping.md).
pub const DISTAL_MODES: [(&str, [DistalRole; 5]); 3] = {
    use DistalRole::{FollowsJ2 as F, Held as H, Solved as S};
    [
        ("fixed", [H, H, H, H, H]),
        ("coupled", [F, F, F, F, H]),
        ("free", [S, S, S, S, S]),
    ]
};

/// Number of BigHand keypoints.
pub const BIGHAND_JOINTS: usize = 21;

/// BigHand2.2M keypoint names, in file order; the thumb's MCP/PIP/DIP are
/// anatomically its CMC/MCP/IP.
pub const BIGHAND_NAMES: [&str; BIGHAND_JOINTS] = [
    "Wrist", "TMCP", "IMCP", "MMCP", "RMCP", "PMCP", "TPIP", "TDIP", "TTIP", "IPIP", "IDIP",
    "ITIP", "MPIP", "MDIP", "MTIP", "RPIP", "RDIP", "RTIP", "PPIP", "PDIP", "PTIP",
];

/// The BigHand finger letter of each Shadow finger, in `FINGERS` order
/// (index, middle, ring, pinky, thumb).
pub const BIGHAND_FINGERS: [&str; 5] = ["I", "M", "R", "P", "T"];

/// BigHand indices (MCP, PIP, DIP, TIP) per Shadow finger, in `FINGERS` order.
pub const BIGHAND_OF_FINGER: [[usize; 4]; 5] = [
    [2, 9, 10, 11],  // ff: index
    [3, 12, 13, 14], // mf: middle
    [4, 15, 16, 17], // rf: ring
    [5, 18, 19, 20], // lf: little
    [1, 6, 7, 8],    // th: thumb (CMC, MCP, IP, tip)
];

/// BigHand keypoints rigid with the palm: the wrist and the index, middle
/// and ring MCPs (the points the fitted palm frame aligns). The thumb's base
/// moves with the thumb and the little finger's with its metacarpal (LFJ5
/// on the robot, the mobile fifth CMC joint on a human).
pub const BIGHAND_PALM: [usize; 4] = [0, 2, 3, 4];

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

/// The hand crop (docs/reference.md section 5): a metric cube around the hand
/// (DeepPrior++'s 250 mm) resampled to `CROP_SIZE` x `CROP_SIZE` pixels
/// (TeachNet's input). Dataset builds, training and teleop all use it.
pub const CROP_SIZE: usize = 100;
pub const CROP_CUBE_MM: f64 = 250.0;

#[cfg(test)]
mod tests {
    use super::*;

    fn is_joint(n: &str) -> bool {
        SHADOW_JOINTS.contains(&n)
    }

    #[test]
    fn teachnet_joints_are_the_shadow_joints_but_the_wrist() {
        let mut a: Vec<_> = TEACHNET_JOINTS.to_vec();
        let mut b: Vec<_> = SHADOW_JOINTS
            .iter()
            .copied()
            .filter(|j| !WRIST_JOINTS.contains(j))
            .collect();
        a.sort_unstable();
        b.sort_unstable();
        assert_eq!(a, b);
    }

    #[test]
    fn bighand_indices_match_the_names() {
        let kinds = ["MCP", "PIP", "DIP", "TIP"];
        let mut seen = [false; BIGHAND_JOINTS];
        seen[0] = BIGHAND_NAMES[0] == "Wrist";
        for (f, idx) in BIGHAND_OF_FINGER.iter().enumerate() {
            for (k, &i) in idx.iter().enumerate() {
                assert_eq!(
                    BIGHAND_NAMES[i],
                    format!("{}{}", BIGHAND_FINGERS[f], kinds[k])
                );
                assert!(!seen[i], "{} listed twice", BIGHAND_NAMES[i]);
                seen[i] = true;
            }
        }
        assert!(
            seen.iter().all(|&s| s),
            "every BigHand keypoint belongs to a finger"
        );
        let palm = BIGHAND_PALM.map(|i| BIGHAND_NAMES[i]);
        assert_eq!(palm, ["Wrist", "IMCP", "MMCP", "RMCP"]);
    }

    #[test]
    fn wrist_and_distal_joints_exist() {
        assert!(WRIST_JOINTS.iter().all(|j| is_joint(j)));
        for (f, (j1, j2)) in DISTAL_JOINTS.iter().enumerate() {
            let up = FINGERS[f].to_uppercase();
            assert_eq!((*j1, *j2), (&*format!("{up}J1"), &*format!("{up}J2")));
            assert!(is_joint(j1) && is_joint(j2));
        }
        assert!(COUPLED.iter().all(|p| DISTAL_JOINTS.contains(p)));
    }

    #[test]
    fn coupled_mode_follows_the_coupled_pairs() {
        assert_eq!(DISTAL_MODES.map(|(n, _)| n), ["fixed", "coupled", "free"]);
        let (_, roles) = DISTAL_MODES[1];
        for (pair, role) in DISTAL_JOINTS.iter().zip(roles) {
            assert_eq!(role == DistalRole::FollowsJ2, COUPLED.contains(pair));
        }
    }

    #[test]
    fn keypoints_name_their_links() {
        let kp = shadow_keypoints();
        assert_eq!(kp.len(), 4 * FINGERS.len());
        assert_eq!(kp[0], ("ff_mcp".into(), "ffproximal".into()));
        assert_eq!(kp[19], ("th_tip".into(), "thtip".into()));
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
