//! URDF text to `urdf_rs::Robot`, and resolution of mesh paths.
//!
//! urdf-rs's own `package://` expansion shells out to ROS tools and panics
//! without them, so paths are resolved here against user-given directories.
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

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
    // urdf-rs is a serde parser; guard against a panic on odd input anyway.
    let parsed = std::panic::catch_unwind(|| urdf_rs::read_from_string(xml));
    match parsed {
        Ok(Ok(robot)) => Ok(robot),
        Ok(Err(e)) => Err(Error::Urdf(format!("malformed URDF: {e}"))),
        Err(_) => Err(Error::Urdf("malformed URDF: the parser failed".into())),
    }
}

impl LoadOptions {
    /// Resolves a mesh `filename` attribute to an existing file.
    pub fn resolve(&self, filename: &str) -> std::result::Result<PathBuf, String> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (pkg, rel) = rest.split_once('/').unwrap_or((rest, ""));
            for dir in &self.package_paths {
                let inside = dir.join(pkg).join(rel);
                if inside.is_file() {
                    return Ok(inside);
                }
                if dir.file_name().is_some_and(|n| n == pkg) && dir.join(rel).is_file() {
                    return Ok(dir.join(rel));
                }
            }
            return Err(format!(
                "'{filename}' not found in package paths {:?}",
                self.package_paths
            ));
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
            Err(format!("mesh file '{}' not found", full.display()))
        }
    }
}
