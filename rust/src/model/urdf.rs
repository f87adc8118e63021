//! URDF text to `urdf_rs::Robot`, and resolution of mesh paths.
//!
//! urdf-rs's own `package://` expansion shells out to ROS tools and panics
//! without them, so paths are resolved here against user-given directories.
use std::path::{Component, Path, PathBuf};

use super::geometry::ShapeError;
use crate::error::{Error, Result};

/// Deepest element nesting accepted. URDFs nest about six deep; the
/// recursive XML parsers overflow the stack (a crash no `catch_unwind`
/// stops) some thousands deep, so nesting is bounded before parsing.
pub const MAX_XML_DEPTH: usize = 64;

/// Where to find files a URDF refers to.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Directories searched for `package://NAME/...`: either a directory that
    /// holds `NAME/`, or the package directory itself (its name is `NAME`).
    pub package_paths: Vec<PathBuf>,
    /// Base for relative mesh paths (the URDF file's directory when loaded from a file).
    pub base_dir: Option<PathBuf>,
}

pub fn parse(xml: &str) -> Result<urdf_rs::Robot> {
    if xml.trim().is_empty() {
        return Err(Error::Urdf("empty URDF text".into()));
    }
    check_nesting(xml)?;
    // urdf-rs is a serde parser; guard against a panic on odd input anyway.
    let parsed = std::panic::catch_unwind(|| urdf_rs::read_from_string(xml));
    match parsed {
        Ok(Ok(robot)) => Ok(robot),
        Ok(Err(e)) => Err(Error::Urdf(format!("malformed URDF: {e}"))),
        Err(_) => Err(Error::Urdf("malformed URDF: the parser failed".into())),
    }
}

/// Element nesting of `xml` up to `MAX_XML_DEPTH`, by a scan for tags that
/// skips comments, CDATA, processing instructions, declarations and quoted
/// attribute values as the parsers do. Malformed text is left to them.
fn check_nesting(xml: &str) -> Result<()> {
    let b = xml.as_bytes();
    let after = |from: usize, pat: &[u8]| {
        b[from.min(b.len())..]
            .windows(pat.len())
            .position(|w| w == pat)
            .map(|p| from + p + pat.len())
    };
    let (mut i, mut depth) = (0, 0usize);
    while let Some(p) = b[i..].iter().position(|&c| c == b'<') {
        let at = i + p;
        let rest = &b[at..];
        let end = if rest.starts_with(b"<!--") {
            after(at + 4, b"-->")
        } else if rest.starts_with(b"<![CDATA[") {
            after(at + 9, b"]]>")
        } else if rest.starts_with(b"<?") {
            after(at + 2, b"?>")
        } else if rest.starts_with(b"<!") {
            let end = tag_end(b, at);
            // Entities could hide nesting from this scan; URDFs have no DTD.
            if end.is_some_and(|e| b[at..e].contains(&b'[')) {
                return Err(Error::Urdf(
                    "malformed URDF: internal DTD subsets are not supported".into(),
                ));
            }
            end
        } else if rest.starts_with(b"</") {
            depth = depth.saturating_sub(1);
            after(at + 2, b">")
        } else {
            let end = tag_end(b, at);
            if end.is_some_and(|e| b[e - 2] != b'/') {
                depth += 1;
                if depth > MAX_XML_DEPTH {
                    return Err(Error::Urdf(format!(
                        "malformed URDF: elements nest deeper than {MAX_XML_DEPTH} levels"
                    )));
                }
            }
            end
        };
        match end {
            Some(e) => i = e,
            None => break,
        }
    }
    Ok(())
}

/// Index after the `>` closing the tag that starts at `at`, outside quotes.
fn tag_end(b: &[u8], at: usize) -> Option<usize> {
    let mut quote = None;
    for (k, &c) in b.iter().enumerate().skip(at + 1) {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == b'"' || c == b'\'' => quote = Some(c),
            None if c == b'>' => return Some(k + 1),
            None => {}
        }
    }
    None
}

/// Whether `rel` stays under the directory it is joined to: relative, and
/// no `..` climbs above it.
fn stays_inside(rel: &str) -> bool {
    let mut depth = 0usize;
    for c in Path::new(rel).components() {
        match c {
            Component::Normal(_) => depth += 1,
            Component::CurDir => {}
            Component::ParentDir if depth > 0 => depth -= 1,
            _ => return false,
        }
    }
    true
}

impl LoadOptions {
    /// Resolves a mesh `filename` attribute to an existing file; a
    /// `package://` path that leaves its package is refused.
    pub fn resolve(&self, filename: &str) -> std::result::Result<PathBuf, ShapeError> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (pkg, rel) = rest.split_once('/').unwrap_or((rest, ""));
            let one_name = !pkg.is_empty() && !matches!(pkg, "." | "..");
            if !(one_name && stays_inside(rel)) {
                return Err(ShapeError::Invalid(format!(
                    "'{filename}' leaves its package: paths must stay inside the package root"
                )));
            }
            for dir in &self.package_paths {
                let inside = dir.join(pkg).join(rel);
                if inside.is_file() {
                    return Ok(inside);
                }
                if dir.file_name().is_some_and(|n| n == pkg) && dir.join(rel).is_file() {
                    return Ok(dir.join(rel));
                }
            }
            return Err(ShapeError::Skipped(format!(
                "'{filename}' not found in package paths {:?}",
                self.package_paths
            )));
        }
        let plain = filename.strip_prefix("file://").unwrap_or(filename);
        let path = Path::new(plain);
        let full = match (&self.base_dir, path.is_relative()) {
            (Some(base), true) => base.join(path),
            _ => path.to_path_buf(),
        };
        if full.is_file() {
            Ok(full)
        } else {
            Err(ShapeError::Skipped(format!(
                "mesh file '{}' not found",
                full.display()
            )))
        }
    }
}
