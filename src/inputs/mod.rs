//! Inputs: what a run is made from. The scene file (`scene`: its schema,
//! loading, validation, overrides), the bodies and their motion (`body`),
//! and the sewing patterns (`pattern`: SVG and GarmentCode, the mesher).
//! Nothing here names the model or anything above it.

pub mod body;
pub mod pattern;
pub mod scene;
