//! # facetalk-core
//!
//! The foundation of facetalk, a speech-driven 3D face animation system:
//!
//! - [`tensor`] and [`ops`]: a small row-major `f32` tensor and the kernels the models run on (GEMM,
//!   normalisations, activations, convolution, interpolation, attention), each matching PyTorch;
//! - [`weights`]: memory-mapped safetensors weights, looked up by name with shape checks;
//! - [`quantizer`]: the codebook look-up of the two-stage model's motion prior;
//! - [`arkit`], [`mesh`], [`morph`], [`motion`]: the ARKit-52 names, face meshes, their deformation by
//!   morph targets or vertex offsets, and per-frame blendshape motion;
//! - [`import`], [`gltf_export`]: reading heads from glTF/GLB and OBJ, and writing
//!   a head with its animation as GLB; [`output`] writes files atomically.
//!
//! Public signatures use plain Rust types (`Vec<f32>`, `[f32; 3]`) so that any engine can embed it.

pub mod arkit;
pub mod gltf_export;
pub mod import;
pub mod mesh;
pub mod morph;
pub mod motion;
pub mod ops;
pub mod output;
pub mod quantizer;
pub mod sampling;
pub mod tensor;
pub mod weights;

pub use mesh::{Material, Mesh, MeshError, Submesh};
pub use morph::{MorphRig, MorphTarget};
pub use motion::{Motion, MotionError};
pub use quantizer::{Codebook, Quantized};
pub use sampling::RigMotion;
pub use tensor::{ShapeError, Tensor};
pub use weights::{Weights, WeightsError, WeightsPrefix};
