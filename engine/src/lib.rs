//! The grsh engine: what every renderer, accelerator and primitive plugin agrees on.
//!
//! It owns the scene graph (a DAG of nodes with transforms), the backend-neutral
//! [`geometry`] description that primitives hand to accelerators, Phong materials, point
//! lights, the A4 camera, images with colour and depth, and the plugin traits:
//! [`Primitive`], [`Accelerator`], [`Renderer`], [`Collider`], [`ShadowProvider`],
//! [`StrandShader`], [`StrandCompositor`], [`Plugin`] and the [`Registry`] that finds
//! each by name; and the frame [`pipeline`] that puts named stages together.
//!
//! Architecture invariant: this crate names no plugin and imports no FFI, no Lua and no
//! OpenGL. Plugins depend on it; it depends on none of them. Backends read a primitive's
//! [`Geometry`] description; nothing here downcasts or matches on kind names.

pub mod budget;
pub mod camera;
pub mod cube_faces;
pub mod error;
pub mod fibre;
pub mod geometry;
pub mod image;
pub mod lighting;
pub mod obj;
pub mod occlusion;
pub mod output;
pub mod parallel;
pub mod params;
pub mod pipeline;
pub mod plugin;
pub mod primitives;
pub mod progress;
pub mod scene;
pub mod script;
pub mod spatial;
pub mod strands;
pub mod tiles;
pub mod traits;

pub use camera::Camera;
pub use error::{EngineError, Result};
pub use geometry::{Aabb, CurveSet, CustomGeometry, CustomHit, Geometry, SphereSet, TriangleMesh};
pub use image::Image;
pub use lighting::{HairMaterial, Material, Pigment, PointLight};
pub use params::{FieldParam, ModifierUse, ParamArg, ParamKind, ParamSet, ParamSpec, ParamValue, StageParams};
pub use pipeline::{FramePlan, FrameRequest, FrameSettings, OutputSettings, Rendered, Transfer};
pub use plugin::{Plugin, Preset, PrimitiveContext, PrimitiveFactory, Registry};
pub use progress::Progress;
pub use scene::{FlatScene, NodeId, NodeKind, SceneGraph, TransformOp, TransformOrder};
pub use script::{FieldError, Returns, ScriptFn, ScriptFunction};
pub use strands::{read_strands, write_strands_to, StrandFormat, StrandMaterialInfo};
pub use tiles::{PixelRect, Tile, TileSpec};
pub use traits::{transmittance_byte, GpuStrandShading, MAX_GPU_LIGHTS, MAX_GPU_MATERIALS};
pub use traits::{
    Accelerator, Collider, ColliderFactory, ColliderShape, CompositeJob, CompositeOutput, Hit, InstanceDesc,
    LightSample, LitStrands, PixelMeaning, Primitive, Ray, RenderContext, RenderJob, RenderOptions, RenderOutput,
    RenderStats, Renderer, SceneGeometry, ShadowProvider, ShadowProviderFactory, StrandCompositor, StrandPoint,
    StrandShader, TraceableScene,
};
pub use traits::{PerStrand, StrandModifier, StrandRoots};

/// Re-exported so that plugins use the same vector types as the engine.
pub use glam;
