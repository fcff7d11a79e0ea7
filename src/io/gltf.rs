//! Placeholder while the loader is written.
#![allow(missing_docs, unused)]
use super::{Error, LoadLimits, SceneDescription};
use std::path::Path;
pub fn load(path: &Path, _limits: &LoadLimits) -> Result<SceneDescription, Error> {
    Err(Error::new(path, "not written yet"))
}
