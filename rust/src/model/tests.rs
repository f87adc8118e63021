//! Hostile URDFs: each is an error naming what is wrong, never a crash or a
//! silently odd model.
use std::path::PathBuf;

use super::*;

/// Two links and a revolute joint; `joint` goes inside the joint element,
/// `extra` inside the robot.
fn robot(joint: &str, extra: &str) -> String {
    format!(
        r#"<robot name="r"><link name="a"/><link name="b"/>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
        <axis xyz="1 0 0"/>{joint}</joint>{extra}</robot>"#
    )
}

const LIMIT: &str = r#"<limit lower="0" upper="1" effort="1" velocity="1"/>"#;

fn load_err(xml: &str) -> String {
    HandModel::from_urdf_str(xml, &LoadOptions::default())
        .unwrap_err()
        .to_string()
}

fn nested(levels: usize) -> String {
    let open = "<x>".repeat(levels);
    let close = "</x>".repeat(levels);
    robot(LIMIT, &format!("<gazebo>{open}{close}</gazebo>"))
}

#[test]
fn deep_nesting_is_refused_before_parsing() {
    // 16,000 levels crashed the recursive parsers (a stack overflow).
    let e = load_err(&nested(16_000));
    assert!(e.contains("nest deeper than 64"), "{e}");
    // robot > gazebo > x...: the limit itself still parses.
    assert!(HandModel::from_urdf_str(&nested(62), &LoadOptions::default()).is_ok());
    assert!(load_err(&nested(63)).contains("nest deeper"));
    // Comments, CDATA, quoted '>' and self-closing tags do not count.
    let tricky = robot(
        LIMIT,
        r#"<!-- <x><x><x> --><gazebo a="1>2"><![CDATA[<x><x>]]><y/></gazebo>"#,
    );
    assert!(HandModel::from_urdf_str(&tricky, &LoadOptions::default()).is_ok());
    let dtd = format!("<!DOCTYPE r [<!ENTITY e \"x\">]>{}", robot(LIMIT, ""));
    assert!(load_err(&dtd).contains("DTD"));
}

#[test]
fn duplicate_joint_names_are_refused() {
    let xml = r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
        <limit lower="0" upper="1" effort="1" velocity="1"/></joint>
        <joint name="j" type="revolute"><parent link="b"/><child link="c"/>
        <limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    assert!(load_err(xml).contains("duplicate joint 'j'"));
}

#[test]
fn non_finite_mimic_and_limits_are_refused() {
    let mimic = |attrs: &str| {
        format!(
            r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
            <joint name="j" type="revolute"><parent link="a"/><child link="b"/>{LIMIT}</joint>
            <joint name="m" type="revolute"><parent link="b"/><child link="c"/>{LIMIT}
            <mimic joint="j" {attrs}/></joint></robot>"#
        )
    };
    assert!(HandModel::from_urdf_str(&mimic(r#"multiplier="2""#), &LoadOptions::default()).is_ok());
    assert!(load_err(&mimic(r#"multiplier="nan""#)).contains("joint 'm' mimic multiplier"));
    assert!(load_err(&mimic(r#"offset="inf""#)).contains("joint 'm' mimic offset"));
    let e = load_err(&robot(
        r#"<limit lower="-inf" upper="inf" effort="1" velocity="1"/>"#,
        "",
    ));
    assert!(e.contains("joint 'j'") && e.contains("continuous"), "{e}");
    // URDF 1.2: omitted limits are infinite.
    let v12 = robot(r#"<limit effort="1" velocity="1"/>"#, "")
        .replace(r#"<robot name="r">"#, r#"<robot name="r" version="1.2">"#);
    assert!(load_err(&v12).contains("non-finite limits"));
}

#[test]
fn geometry_outside_f32_range_is_refused_with_the_link() {
    let link = |geom: &str| {
        robot(
            LIMIT,
            &format!(r#"<link name="big"><collision>{geom}</collision></link>"#),
        )
        .replace(r#"<link name="b"/>"#, "")
        .replace(r#"<child link="b"/>"#, r#"<child link="big"/>"#)
    };
    let ok = link(r#"<geometry><box size="1 1 1"/></geometry>"#);
    assert!(HandModel::from_urdf_str(&ok, &LoadOptions::default()).is_ok());
    for (geom, what) in [
        (r#"<geometry><box size="1e39 1 1"/></geometry>"#, "box size"),
        (
            r#"<geometry><sphere radius="1e7"/></geometry>"#,
            "sphere radius",
        ),
        (
            r#"<origin xyz="0 0 1e300"/><geometry><sphere radius="1"/></geometry>"#,
            "origin xyz",
        ),
        (
            r#"<geometry><mesh filename="m.stl" scale="1e39 1 1"/></geometry>"#,
            "mesh scale",
        ),
    ] {
        let e = load_err(&link(geom));
        assert!(
            e.contains("link 'big' collision") && e.contains(what),
            "{e}"
        );
    }
    let far = robot(&format!(r#"<origin xyz="1e9 0 0"/>{LIMIT}"#), "");
    assert!(load_err(&far).contains("joint 'j' origin xyz"));
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("shadowmap-model-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn mesh_robot(filename: &str) -> String {
    robot(
        LIMIT,
        &format!(
            r#"<link name="m"><visual><geometry><mesh filename="{filename}"/></geometry></visual></link>
            <joint name="f" type="fixed"><parent link="b"/><child link="m"/></joint>"#
        ),
    )
}

/// A binary STL of one triangle whose header claims `claimed`, with vertex x `x`.
fn stl(claimed: u32, x: f32) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend(claimed.to_le_bytes());
    b.extend([0u8; 12]);
    for v in [[x, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0f32]] {
        v.iter().for_each(|c| b.extend(c.to_le_bytes()));
    }
    b.extend([0u8; 2]);
    b
}

#[test]
fn truncated_or_huge_meshes_are_refused_with_the_file() {
    let dir = tmpdir("stl");
    let opts = LoadOptions {
        base_dir: Some(dir.clone()),
        ..Default::default()
    };
    std::fs::write(dir.join("ok.stl"), stl(1, 1.0)).unwrap();
    std::fs::write(dir.join("cut.stl"), stl(1000, 1.0)).unwrap();
    std::fs::write(dir.join("far.stl"), stl(1, 3e38)).unwrap();
    let m = HandModel::from_urdf_str(&mesh_robot("ok.stl"), &opts).unwrap();
    assert!(m.geometry_warnings.is_empty(), "{:?}", m.geometry_warnings);
    let e = HandModel::from_urdf_str(&mesh_robot("cut.stl"), &opts)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("link 'm'") && e.contains("cut.stl") && e.contains("1000"),
        "{e}"
    );
    let e = HandModel::from_urdf_str(&mesh_robot("far.stl"), &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("far.stl") && e.contains("out of range"), "{e}");
    // A missing file stays a warning.
    let m = HandModel::from_urdf_str(&mesh_robot("none.stl"), &opts).unwrap();
    assert_eq!(m.geometry_warnings.len(), 1);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn package_paths_may_not_leave_the_package() {
    let dir = tmpdir("pkg");
    std::fs::create_dir_all(dir.join("p/meshes")).unwrap();
    std::fs::write(dir.join("p/meshes/ok.stl"), stl(1, 1.0)).unwrap();
    std::fs::write(dir.join("secret.stl"), stl(1, 1.0)).unwrap();
    let opts = LoadOptions {
        package_paths: vec![dir.clone()],
        ..Default::default()
    };
    for inside in [
        "package://p/meshes/ok.stl",
        "package://p/meshes/../meshes/ok.stl",
    ] {
        let m = HandModel::from_urdf_str(&mesh_robot(inside), &opts).unwrap();
        assert!(
            m.geometry_warnings.is_empty(),
            "{inside}: {:?}",
            m.geometry_warnings
        );
    }
    for escape in [
        "package://p/../secret.stl",
        "package://p/meshes/../../secret.stl",
        "package://../secret.stl",
        "package://p//etc/passwd",
    ] {
        let e = HandModel::from_urdf_str(&mesh_robot(escape), &opts)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("leaves its package") && e.contains("link 'm'"),
            "{e}"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}
