//! What the render host (`examples/render/`) and the accuracy harness (`examples/accuracy/`)
//! share: the command line ([`args`]), the scenes and how they are framed ([`scene`],
//! [`camera`]), and the render host's default visibility setting, which the harness measures.
//! Each includes this folder with `#[path = "../common/mod.rs"] mod common;` (examples of one
//! package share no library of their own), next to its `mod trace;`.
#![allow(dead_code)] // each program uses its own part

pub mod args;
pub mod camera;
pub mod scene;

/// The render host's faces per hemisphere (`--faces`): the default preset's.
pub const FACES: u32 = igloo::Quality::Default.faces();
/// Voxels along the longest side of the density grid: the presets'.
pub const DENSITY_RESOLUTION: u32 = igloo::PRESET_DENSITY_RESOLUTION;
/// The hair's radius as the hosts count it for the built-in ball, whose distances (`--density`)
/// are in its own units: half its bounding box's diagonal is larger, but the ball's defaults were
/// measured at this radius.
pub const BUILTIN_HAIR_RADIUS: f32 = 1.8;
/// The render host's `--density`: the far field from the density grid beyond this distance,
/// in units of the hair's radius / 1.8 (the built-in ball's radius) for scenes other than the
/// built-in ball: the presets' ([`igloo::Options::preset`]).
pub const DENSITY_BEYOND: f32 = igloo::PRESET_DENSITY_BEYOND * BUILTIN_HAIR_RADIUS;
/// Most segments projected one by one per shading point (`--near`): the presets'.
pub const NEAR_SEGMENTS: u32 = igloo::PRESET_NEAR_SEGMENTS;
/// Largest accepted `--near`, in every host.
pub const MAX_NEAR_SEGMENTS: u32 = 1 << 20;
